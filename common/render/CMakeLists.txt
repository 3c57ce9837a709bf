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

hfv_add_bench(render_bench SOURCES render_bench.cpp DEPS hfv_render hfv_surface)
