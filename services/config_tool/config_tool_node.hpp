// hfv-config: builds and checks system configs for deploy scripts and scenarios.
//
//   hfv-config check FILE                              validate; prints "ok" or the issues (file:line:col field)
//       Validates the file against the schema and its cross-field rules, then builds the scene every service
//       builds (model::Scene: chains, laws, IK, home in reach, every visited spot in the camera's view), so a
//       config that passes is one the services start with.
//   hfv-config get FILE FIELD                          print one scalar field of a valid config, e.g.
//       ecm_view.enabled (a dotted path of singular fields); an unset field prints its default, as the services
//       read it. For deploy scripts (deploy/up starts hfv-ecm only when ecm_view.enabled is true).
//   hfv-config merge --base FILE [--overlay FILE]... --out FILE
//       A scenario overlay is a partial hfv.config.System in text format (e.g. `skin { stiffness_n_per_m: 2000 }`).
//       Fields set in an overlay replace the base's: sub-messages merge field by field, a repeated field given
//       in an overlay replaces the whole list, scalars are overwritten. The result is validated like any
//       config and written as text format with a header naming its sources.
// Exit: 0 ok, 1 invalid config or unreadable file, 2 bad command line (or an unknown FIELD).
// Not a service: no DDS, files only; it prints its result on stdout and the issues on stderr.
#pragma once

namespace hfv::config_tool {

/// The whole command line (the commands above; --help or -h prints the usage). Returns the exit code.
int Main(int argc, char** argv);

}  // namespace hfv::config_tool
