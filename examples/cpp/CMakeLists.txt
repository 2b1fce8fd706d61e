# The README's C++ example as a project of its own, built against an installed
# rpdhmm with the two lines the README shows:
#
#   cmake -S examples/cpp -B build/example -DCMAKE_PREFIX_PATH=/usr/local
#   cmake --build build/example && build/example/generate
cmake_minimum_required(VERSION 3.18...4.5)
project(rpdhmm_example LANGUAGES CXX)

find_package(rpdhmm REQUIRED)
add_executable(generate generate.cpp)
target_link_libraries(generate PRIVATE rpdhmm::rpdhmm)
