# Endoscope image renderer (skin, instrument cylinders, landmark spheres, blur, noise). OpenCV core only.
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(Threads REQUIRED)
hfv_add_library(hfv_render SOURCES render.cpp DEPS hfv_camera hfv_frames ${OpenCV_LIBS} Threads::Threads)
target_include_directories(hfv_render SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
# The per-row ray-casting, blur and noise loops rely on auto-vectorisation, which -O2 (GCC 12) barely does;
# -fno-math-errno and -fno-trapping-math let sqrt and the branch-free selects vectorise (nothing here reads errno
# or floating-point exception flags).
target_compile_options(hfv_render PRIVATE -O3 -fno-math-errno -fno-trapping-math)

hfv_add_test(render_test SOURCES render_test.cpp DEPS hfv_render opencv_imgproc)

find_package(benchmark REQUIRED)
add_executable(render_bench render_bench.cpp)
target_link_libraries(render_bench PRIVATE hfv_render hfv_surface benchmark::benchmark)
hfv_target_defaults(render_bench)
add_test(NAME render_bench COMMAND render_bench --benchmark_min_time=0.2)
set_tests_properties(render_bench PROPERTIES LABELS bench)
