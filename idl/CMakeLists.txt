# Wire types: fastddsgen generates the C++ types and PubSubTypes into the build tree at build time.
find_program(FASTDDSGEN fastddsgen REQUIRED)

set(HFV_IDL_FILES hfv.idl)
set(HFV_IDL_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen/hfv/msg)
set(HFV_IDL_SOURCES)
foreach(idl ${HFV_IDL_FILES})
  get_filename_component(stem ${idl} NAME_WE)
  set(outs ${HFV_IDL_OUT}/${stem}.h ${HFV_IDL_OUT}/${stem}.cxx
           ${HFV_IDL_OUT}/${stem}PubSubTypes.h ${HFV_IDL_OUT}/${stem}PubSubTypes.cxx)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${HFV_IDL_OUT}
    COMMAND ${FASTDDSGEN} -replace -d ${HFV_IDL_OUT} ${CMAKE_CURRENT_SOURCE_DIR}/${idl} > ${CMAKE_CURRENT_BINARY_DIR}/${stem}.fastddsgen.log
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${idl}
    COMMENT "fastddsgen ${idl}"
    VERBATIM)
  list(APPEND HFV_IDL_SOURCES ${outs})
endforeach()

add_library(hfv_msgs STATIC ${HFV_IDL_SOURCES})
# Generated code: no project warnings, no -Werror (docs/METHOD.md §Tests).
target_compile_options(hfv_msgs PRIVATE -w)
target_include_directories(hfv_msgs SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/gen)
target_link_libraries(hfv_msgs PUBLIC fastrtps fastcdr)
