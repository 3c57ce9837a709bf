// supervisor::Params of hfv-supervisor (common/supervisor) from the validated system config.
// Not real-time safe: allocates and may throw; call it at configure time.
#pragma once

#include "config/system_config.hpp"
#include "supervisor/task_machine.hpp"

namespace hfv::model {

/// Params from a validated config: task section, spot count (task.spots_to_visit, 0 = every spot of the
/// layout), jaw from psm.jaw (rest = position_rad, closed = lower_rad, open = min(upper_rad, rest + 0.5)).
/// Throws std::invalid_argument naming the field if the values cannot drive the machine.
supervisor::Params MakeSupervisorParams(const config::System& system);

}  // namespace hfv::model
