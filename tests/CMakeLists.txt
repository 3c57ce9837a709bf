# Multi-process integration tests: each runs alone (RESOURCE_LOCK) on its own DDS domain id, inside a private
# network namespace (docs/METHOD.md §Network, §Tests).
#
# Exit code 77 means "skipped" to every test here (SKIP_RETURN_CODE), always with the reason printed: netns_run.sh
# when it cannot create a namespace (neither root nor unprivileged user namespaces), multihost_run.sh when not
# root, a check whose npm packages are missing (tests/mcap_js/check.sh). ctest lists such tests as "Skipped" and
# deploy/test repeats them at its end; a skip is never counted as a pass.
set(HFV_NETNS ${CMAKE_CURRENT_SOURCE_DIR}/integration/netns_run.sh)
set(HFV_SKIP_CODE 77)

# DDS Security (docs/DEPLOYMENT.md §Security). Services default to it on; a test that starts them says which way it
# wants them: with the test PKI (--pki ${HFV_TEST_PKI}, made once per ctest run by the fixture below) or, by
# default for the process tests that predate it, off through HFV_SECURITY=off in their environment. deploy/up
# makes a PKI in each run folder by itself, so the tests that go through deploy/ run with security on.
set(HFV_TEST_PKI ${PROJECT_BINARY_DIR}/test-pki)
add_test(NAME security_pki COMMAND ${PROJECT_SOURCE_DIR}/deploy/pki --out ${HFV_TEST_PKI} --force)
# A second deployment with a CA of its own: its documents must be refused by the first one's participants.
add_test(NAME security_pki_other COMMAND ${PROJECT_SOURCE_DIR}/deploy/pki --out ${HFV_TEST_PKI}-other --force)
# deploy/pki asks the six services of this build for their ports.
set_tests_properties(security_pki security_pki_other PROPERTIES LABELS "integration;security" TIMEOUT 60
                                                               FIXTURES_SETUP hfv_pki
                                                               ENVIRONMENT HFV_BUILD_DIR=${PROJECT_BINARY_DIR})

# hfv_add_netns_test(<name> <domain id> SOURCES ... DEPS ... [ARGS ...] [TIMEOUT s]): a test binary run as
# `netns_run.sh <binary> --domain <id> ARGS...` from the repository root, label integration, serialised with
# every other process test. ARGS may use generator expressions, e.g. `--sim $<TARGET_FILE:hfv-sim>`.
function(hfv_add_netns_test name domain)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;DEPS;ARGS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 180)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/integration)
  hfv_target_defaults(${name})
  add_test(NAME ${name} COMMAND ${HFV_NETNS} $<TARGET_FILE:${name}> --domain ${domain} ${ARG_ARGS}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES LABELS integration TIMEOUT ${ARG_TIMEOUT} RESOURCE_LOCK hfv_processes
                                           SKIP_RETURN_CODE ${HFV_SKIP_CODE} ENVIRONMENT HFV_SECURITY=off)
endfunction()

# Domain ids: each test owns a block of 5 starting at the id given here.
hfv_add_netns_test(dds_roundtrip_test 11 SOURCES integration/dds_roundtrip_test.cpp DEPS hfv_dds)
hfv_add_netns_test(dds_malformed_test 20 SOURCES integration/dds_malformed_test.cpp DEPS hfv_dds)
hfv_add_netns_test(ports_test 25 SOURCES integration/ports_test.cpp DEPS hfv_dds hfv_service)
hfv_add_netns_test(sim_process_test 50 SOURCES integration/sim_process_test.cpp DEPS hfv_dds hfv_service hfv_model
                   ARGS --sim $<TARGET_FILE:hfv-sim>)
add_dependencies(sim_process_test hfv-sim)
# hfv-ecm in lockstep with hfv-sim, hfv-camera and hfv-force: the endoscope brings the tool into view within its
# caps and holds in contact; --help and bad configs (domains 210..214).
hfv_add_netns_test(ecm_process_test 210 SOURCES integration/ecm_process_test.cpp DEPS hfv_dds hfv_service hfv_model
                   ARGS --bin ${PROJECT_BINARY_DIR}/services TIMEOUT 300)
add_dependencies(ecm_process_test hfv-sim hfv-camera hfv-force hfv-ecm hfv-config)
# DDS Security against the real hfv-sim (label security; domains 185..189): an unauthenticated participant sees
# nothing and its commands never arrive; read-only identities cannot write commands; bad security files stop a
# service with a clear error.
hfv_add_netns_test(security_test 185
                   SOURCES integration/security_test.cpp ${PROJECT_SOURCE_DIR}/services/session_key_cache.cpp
                   DEPS hfv_dds hfv_service OpenSSL::Crypto ${CMAKE_DL_LIBS}
                   ARGS --sim $<TARGET_FILE:hfv-sim> --pki ${HFV_TEST_PKI} --other-pki ${HFV_TEST_PKI}-other)
set_property(TEST security_test APPEND PROPERTY LABELS security)
set_tests_properties(security_test PROPERTIES FIXTURES_REQUIRED hfv_pki)
target_include_directories(security_test PRIVATE ${PROJECT_SOURCE_DIR}/services)
add_dependencies(security_test hfv-sim)
# hfv-force as a process: lockstep ticks vs the library, realtime staleness, bad config, SIGTERM (domains 40..44).
hfv_add_netns_test(force_service_test 40 SOURCES integration/force_service_test.cpp DEPS hfv_force hfv_model hfv_dds
                   ARGS --force-bin $<TARGET_FILE:hfv-force>)
add_dependencies(force_service_test hfv-force)
hfv_add_netns_test(supervisor_process_test 60 SOURCES integration/supervisor_process_test.cpp
  DEPS hfv_dds hfv_config hfv_journal ARGS --supervisor $<TARGET_FILE:hfv-supervisor>)
add_dependencies(supervisor_process_test hfv-supervisor)
# The closed loop end to end: the six services and the judge (hfv-evaluate) as separate binaries; the bar
# recomputed from the test's own recording by a second implementation and compared with summary.json
# (domains 80..84).
hfv_add_netns_test(e2e_test 80 SOURCES integration/e2e_test.cpp DEPS hfv_dds hfv_service hfv_metrics hfv_model
                   ARGS --bin ${PROJECT_BINARY_DIR}/services --pki ${HFV_TEST_PKI} TIMEOUT 1200)
set_tests_properties(e2e_test PROPERTIES FIXTURES_REQUIRED hfv_pki)
add_dependencies(e2e_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config hfv-evaluate)
# The report-parity profile through deploy/demo (--no-build: this build's services under supervisord, hfv-record,
# hfv-evaluate, hfv-report), all 4 of its spots, judged from the run's recording (label parity; domain 130).
hfv_add_netns_test(parity_test 130 SOURCES integration/parity_test.cpp
                   DEPS hfv_mcap hfv_dds_decode hfv_config hfv_report_proto hfv_model hfv_journal hfv_camera
                   ARGS --build ${PROJECT_BINARY_DIR} TIMEOUT 1800)
set_property(TEST parity_test APPEND PROPERTY LABELS parity)
add_dependencies(parity_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-record
                 hfv-evaluate hfv-config hfv-report)
# Fault injection on the closed loop (label fault): kill -9 / SIGSTOP of services during SERVO (hfv-ecm's too, judged
# by hfv-evaluate), a saturating force sensor, bad and missing configs; invariants from the test's own recording
# (domains 110..114).
hfv_add_netns_test(fault_test 110 SOURCES integration/fault_test.cpp DEPS hfv_dds hfv_service hfv_config hfv_journal
                   hfv_report_proto ARGS --bin ${PROJECT_BINARY_DIR}/services TIMEOUT 900)
set_property(TEST fault_test APPEND PROPERTY LABELS fault)
add_dependencies(fault_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config hfv-ecm
                 hfv-evaluate)
# Command integrity on the closed loop (label fault): a second hfv-ik during SERVO makes the sim hold naming it until
# the operator clears it (domains 200..204).
hfv_add_netns_test(commander_test 200 SOURCES integration/commander_test.cpp DEPS hfv_dds hfv_service hfv_config
                   hfv_journal ARGS --bin ${PROJECT_BINARY_DIR}/services TIMEOUT 600)
set_property(TEST commander_test APPEND PROPERTY LABELS fault)
add_dependencies(commander_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config
                 hfv-monitor)
# An operator pauses and resumes a running lockstep task with hfv-monitor pub; the supervisor's journal shows both
# (domain 150).
hfv_add_netns_test(operator_test 150 SOURCES integration/operator_test.cpp
                   DEPS hfv_dds hfv_service hfv_config hfv_journal hfv_supervisor
                   ARGS --bin ${PROJECT_BINARY_DIR}/services TIMEOUT 300)
add_dependencies(operator_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config
                 hfv-monitor)
# Two rigs side by side on one domain, each in its own DDS partition (label multirig; domains 170..174).
hfv_add_netns_test(rigs_test 170 SOURCES integration/rigs_test.cpp DEPS hfv_dds hfv_service hfv_config hfv_journal
                   ARGS --bin ${PROJECT_BINARY_DIR}/services TIMEOUT 600)
set_property(TEST rigs_test APPEND PROPERTY LABELS multirig)
add_dependencies(rigs_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config)
# deploy/campaign, small: 2 episodes on 2 rigs at once (label campaign; domain 178).
add_test(NAME campaign_smoke COMMAND ${HFV_NETNS} ${CMAKE_CURRENT_SOURCE_DIR}/integration/campaign_smoke.sh
         ${PROJECT_BINARY_DIR} 178 WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(campaign_smoke PROPERTIES LABELS "integration;campaign" TIMEOUT 600 RESOURCE_LOCK hfv_processes
                                                SKIP_RETURN_CODE ${HFV_SKIP_CODE})
# hfv-inproc against the distributed loop: the default scene and every scenario, once in one process and once
# distributed (each in its own network namespace, two at once), their recordings compared message by message,
# each run to 240 s of sim time at most (every scene but the vision-only baseline ends DONE before; label inproc;
# domain 220).
add_test(NAME inproc_test COMMAND ${HFV_NETNS} ${CMAKE_CURRENT_SOURCE_DIR}/integration/inproc_same.sh
         ${PROJECT_BINARY_DIR} 220 --max-sim-time 240 --all WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(inproc_test PROPERTIES LABELS "integration;inproc" TIMEOUT 900 RESOURCE_LOCK hfv_processes
                                             SKIP_RETURN_CODE ${HFV_SKIP_CODE})
# deploy/campaign --engine slurm on a single-node Slurm cluster the test starts and stops itself, against the local
# engine (label slurm; domains 200..206). It makes its own network namespace (it is not run by netns_run.sh).
add_test(NAME slurm_campaign COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/slurm_campaign.sh ${PROJECT_BINARY_DIR} 200
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_campaign PROPERTIES LABELS "integration;slurm;campaign" TIMEOUT 600 RESOURCE_LOCK hfv_processes
                                               SKIP_RETURN_CODE ${HFV_SKIP_CODE})
# The default scenario over three hosts (network namespaces on a bridge, configs/deploy/three_hosts.manifest),
# with the controller host's link cut and healed during SERVO (label multihost; domain 175).
add_executable(multihost_test integration/multihost_test.cpp)
target_link_libraries(multihost_test PRIVATE hfv_dds hfv_service hfv_config hfv_journal GTest::gtest)
target_include_directories(multihost_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/integration)
hfv_target_defaults(multihost_test)
add_test(NAME multihost_test
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/multihost_run.sh $<TARGET_FILE:multihost_test> --domain 175
                 --bin ${PROJECT_BINARY_DIR}/services --manifest ${PROJECT_SOURCE_DIR}/configs/deploy/three_hosts.manifest
                 --observer sup --cut ctrl
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
# Needs root (namespaces, veth pairs, a bridge): skipped with a message otherwise.
set_tests_properties(multihost_test PROPERTIES LABELS "integration;multihost" TIMEOUT 900 RESOURCE_LOCK hfv_processes
                                                SKIP_RETURN_CODE ${HFV_SKIP_CODE})
add_dependencies(multihost_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-config)
# hfv-record / hfv-replay / hfv-monitor against the real hfv-sim (domains 70..74), and, as a test of its own
# from the same binary, a recording read by the official MCAP TypeScript library (tests/mcap_js, npm packages
# from `deploy/setup test`; Skipped when they are missing; domains 140..144).
set(HFV_RECORD_REPLAY_ARGS --sim $<TARGET_FILE:hfv-sim> --record $<TARGET_FILE:hfv-record>
                           --replay $<TARGET_FILE:hfv-replay> --monitor $<TARGET_FILE:hfv-monitor>)
hfv_add_netns_test(record_replay_test 70 SOURCES integration/record_replay_test.cpp
                   DEPS hfv_dds hfv_mcap nlohmann_json::nlohmann_json
                   ARGS ${HFV_RECORD_REPLAY_ARGS} --gtest_filter=-*.TheOfficialMcapLibraryReadsTheRecording)
add_dependencies(record_replay_test hfv-sim hfv-record hfv-replay hfv-monitor)
add_test(NAME mcap_official_reader_test
         COMMAND ${HFV_NETNS} $<TARGET_FILE:record_replay_test> --domain 140 ${HFV_RECORD_REPLAY_ARGS}
                 --gtest_filter=*.TheOfficialMcapLibraryReadsTheRecording
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(mcap_official_reader_test PROPERTIES LABELS "integration;npm" TIMEOUT 180
                     RESOURCE_LOCK hfv_processes SKIP_RETURN_CODE ${HFV_SKIP_CODE}
                     ENVIRONMENT HFV_SECURITY=off)

# Benchmarks over real DDS between processes (label bench: numbers only, not in the default run).
add_executable(image_transport_bench bench/image_transport_bench.cpp)
target_link_libraries(image_transport_bench PRIVATE hfv_dds)
hfv_target_defaults(image_transport_bench)
add_test(NAME image_transport_bench COMMAND ${HFV_NETNS} $<TARGET_FILE:image_transport_bench> --domain 90
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(image_transport_bench PROPERTIES LABELS bench TIMEOUT 120 RESOURCE_LOCK hfv_processes)
# hfv-report on a real two-spot run: every plot holds the recorded samples; headless Chromium renders the page and
# its screenshot lands in report_test_output/ (domains 100..104).
find_program(HFV_CHROMIUM chromium)
if(NOT HFV_CHROMIUM)
  set(HFV_CHROMIUM /usr/bin/chromium)  # the test then fails saying deploy/setup installs it
endif()
# (hfv_report for its OpenCV: the test decodes the recording itself, with common/mcap; hfv_model for X_WE and the
# ECM chain; hfv_dds to command the ECM in its second run.)
hfv_add_netns_test(report_test 100 SOURCES integration/report_test.cpp
  DEPS hfv_mcap hfv_model hfv_report hfv_dds
  ARGS --bin ${PROJECT_BINARY_DIR}/services --out-dir ${CMAKE_CURRENT_BINARY_DIR}/report_test_output
       --chromium ${HFV_CHROMIUM} TIMEOUT 600)
add_dependencies(report_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-record
                 hfv-evaluate hfv-config hfv-report)
# hfv-foxglove during a lockstep run, with Foxglove's own client library (tests/foxglove_js, npm packages from
# `deploy/setup test`; Skipped when they are missing) checking every channel against the recording, and a page
# in headless Chromium drawing a live camera frame; its screenshot lands in foxglove_test_output/ (domains
# 190..192). (hfv_report for its OpenCV: imgcodecs reads the screenshot.)
hfv_add_netns_test(foxglove_test 190 SOURCES integration/foxglove_test.cpp DEPS hfv_report
                   ARGS --bin ${PROJECT_BINARY_DIR}/services --out-dir ${CMAKE_CURRENT_BINARY_DIR}/foxglove_test_output
                        --chromium ${HFV_CHROMIUM} TIMEOUT 300)
set_property(TEST foxglove_test APPEND PROPERTY LABELS npm)
add_dependencies(foxglove_test hfv-sim hfv-camera hfv-force hfv-controller hfv-ik hfv-supervisor hfv-record
                 hfv-config hfv-foxglove)

# Every topic on its QoS class, hfv endpoints vs raw Fast DDS with the same payload, plus the image with
# data-sharing (docs/PERFORMANCE.md; domain 120). deploy/bench runs it with more samples and keeps its JSON.
add_executable(transport_bench bench/transport_bench.cpp)
target_link_libraries(transport_bench PRIVATE hfv_dds)
hfv_target_defaults(transport_bench)
add_test(NAME transport_bench COMMAND ${HFV_NETNS} $<TARGET_FILE:transport_bench> --domain 120
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(transport_bench PROPERTIES LABELS bench TIMEOUT 300 RESOURCE_LOCK hfv_processes)
# The same two figures below DDS: a UDP socket and a futex in shared memory (docs/PERFORMANCE.md).
add_executable(socket_floor_bench bench/socket_floor_bench.cpp)
hfv_target_defaults(socket_floor_bench)
add_test(NAME socket_floor_bench COMMAND ${HFV_NETNS} $<TARGET_FILE:socket_floor_bench> --samples 2000)
set_tests_properties(socket_floor_bench PROPERTIES LABELS bench TIMEOUT 60 RESOURCE_LOCK hfv_processes)
# What deploy/bench runs beside the closed loop: stream rates and deadline misses (not a test by itself).
add_executable(loop_probe bench/loop_probe.cpp)
target_link_libraries(loop_probe PRIVATE hfv_dds hfv_service)
hfv_target_defaults(loop_probe)
# deploy/bench --quick in the default run: every benchmark still runs and results.json is written; no timing is
# asserted (domains 125..127).
add_test(NAME bench_smoke COMMAND ${PROJECT_SOURCE_DIR}/deploy/bench --quick --no-build --domain-base 125
                                  --out ${CMAKE_CURRENT_BINARY_DIR}/bench_smoke WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(bench_smoke PROPERTIES LABELS integration TIMEOUT 300 RESOURCE_LOCK hfv_processes
                     ENVIRONMENT HFV_BUILD_DIR=${PROJECT_BINARY_DIR})

# The camera's spot-frame estimate against the truth on rendered frames, per config (a diagnostic that prints).
add_executable(spot_estimate_probe bench/spot_estimate_probe.cpp)
target_link_libraries(spot_estimate_probe PRIVATE hfv_vision hfv_sim_node hfv_model hfv_control)
hfv_target_defaults(spot_estimate_probe)
