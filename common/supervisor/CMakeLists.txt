# hfv-supervisor's logic as a pure library: the task state machine, the replay of its journal, and the two
# bound together (Sequencer). No DDS, no generated wire types, no config schema (its Params from the config:
# common/model/supervisor_params.hpp).
hfv_add_library(hfv_supervisor SOURCES progress.cpp task_machine.cpp sequencer.cpp
  DEPS hfv_enums hfv_journal)

hfv_add_test(supervisor_task_test SOURCES task_machine_test.cpp DEPS hfv_supervisor hfv_model)
