cmake_minimum_required(VERSION 3.18...3.31)
project(mivs LANGUAGES CXX)

option(MIVS_WERROR "Treat warnings as errors" OFF)
option(MIVS_PYTHON "Build the Python extension _core" ON)
option(MIVS_BUILD_TESTS "Build the C++ unit tests (GoogleTest)" OFF)
option(MIVS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# GCC contracts a * b + c into fused multiply-adds where the instruction set has them
# (-ffp-contract=fast, its default for C++ even under -std=c++17); every recorded result was
# made so, and the flag keeps it so. Clang's default contracts only within an expression, so
# its avx2 and avx512 modules round a few results differently (docs/performance.md).
add_compile_options($<$<CXX_COMPILER_ID:GNU>:-ffp-contract=fast>)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(MIVS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

if(MIVS_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
endif()
# Eigen: a system copy when there is one, else the cmeel-eigen wheel (a build requirement).
find_package(Eigen3 3.4 QUIET NO_MODULE)
if(NOT Eigen3_FOUND AND MIVS_PYTHON)
  execute_process(COMMAND ${Python_EXECUTABLE} -m cmeel cmake
                  OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  list(APPEND CMAKE_PREFIX_PATH ${_cmeel_prefix})
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()
if(NOT Eigen3_FOUND)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()

# One build for every x86-64 CPU: the kernel (cpp/src) is compiled once per instruction-set
# path, each into a module of its own (mivs/_core_<path>), and python/mivs/_core.py imports
# the best one the CPU supports (MIVS_KERNEL_PATH forces one). A path's module runs only on a
# CPU that has its instructions, so inline functions shared by its objects are safe whatever
# copy the linker keeps. Elsewhere (e.g. aarch64) the portable path alone is built.
# Eigen's alignment follows the instruction set unless fixed: objects of different paths
# (the kernel of one path, the bindings compiled once) must agree on the layout and the
# allocation of Eigen's types, so every object uses 64 bytes, AVX-512's.
add_compile_definitions(EIGEN_MAX_ALIGN_BYTES=64 EIGEN_MAX_STATIC_ALIGN_BYTES=64)
set(MIVS_KERNEL_SOURCES cpp/src/histogram.cpp cpp/src/mutual_information.cpp cpp/src/photometric.cpp
                        cpp/src/pixel_set.cpp cpp/src/validate.cpp cpp/src/warped_mi.cpp)
set(MIVS_PATHS portable)
set(MIVS_FLAGS_portable "")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=x86-64-v3 MIVS_HAS_V3)
  check_cxx_compiler_flag(-march=x86-64-v4 MIVS_HAS_V4)
  if(MIVS_HAS_V3)
    list(APPEND MIVS_PATHS avx2)
    set(MIVS_FLAGS_avx2 -march=x86-64-v3)  # AVX2, FMA, BMI2 (Haswell, Zen)
  endif()
  if(MIVS_HAS_V4)
    list(APPEND MIVS_PATHS avx512)
    # AVX-512 F/BW/DQ/VL/CD (Skylake-SP and later); the loops run ~10 % faster in 512-bit vectors
    # (GCC 12 warns, wrongly, that the _mm512_undefined_* of its own intrinsics are uninitialised)
    set(MIVS_FLAGS_avx512 -march=x86-64-v4 -mprefer-vector-width=512
        $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  endif()
endif()

foreach(path IN LISTS MIVS_PATHS)
  add_library(mivs_core_${path} OBJECT EXCLUDE_FROM_ALL ${MIVS_KERNEL_SOURCES})
  target_include_directories(mivs_core_${path} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_link_libraries(mivs_core_${path} PUBLIC Eigen3::Eigen)
  target_compile_options(mivs_core_${path} PRIVATE -Wall -Wextra -Wpedantic $<$<BOOL:${MIVS_WERROR}>:-Werror>)
  target_compile_options(mivs_core_${path} PUBLIC ${MIVS_FLAGS_${path}})
  target_compile_definitions(mivs_core_${path} PUBLIC MIVS_KERNEL_PATH="${path}")
endforeach()

if(MIVS_PYTHON)
  find_package(pybind11 CONFIG REQUIRED)
  include(cmake/ModuleCache.cmake)
  mivs_module_cache_key(MIVS_CACHE_KEY)
  set(MIVS_CACHE_DIR ${CMAKE_BINARY_DIR}/module-cache/${MIVS_CACHE_KEY})
  set(_cached TRUE)
  set(_cached_modules)
  foreach(path IN LISTS MIVS_PATHS)
    file(GLOB _found ${MIVS_CACHE_DIR}/_core_${path}.*)
    if(NOT _found)
      set(_cached FALSE)
    endif()
    list(APPEND _cached_modules ${_found})
  endforeach()
  if(_cached)
    # pip builds in a fresh isolated environment each time, and scikit-build-core then clears
    # CMake's cache and objects; the modules built from the same inputs are reused instead.
    message(STATUS "mivs: modules unchanged (inputs ${MIVS_CACHE_KEY}), reusing ${MIVS_CACHE_DIR}")
    install(FILES ${_cached_modules} DESTINATION mivs)
  else()
    file(GLOB _old LIST_DIRECTORIES true ${CMAKE_BINARY_DIR}/module-cache/*)
    if(_old)
      file(REMOVE_RECURSE ${_old})
    endif()
    # the bindings (the slow part to compile) once, at the baseline instruction set
    add_library(mivs_bindings OBJECT
      cpp/bindings/bind_bspline.cpp
      cpp/bindings/bind_mi.cpp
      cpp/bindings/bind_photometric.cpp
      cpp/bindings/bind_interaction.cpp
      cpp/bindings/bind_warped.cpp)
    target_link_libraries(mivs_bindings PRIVATE pybind11::module Eigen3::Eigen)
    target_include_directories(mivs_bindings PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
    target_compile_options(mivs_bindings PRIVATE -Wall -Wextra $<$<BOOL:${MIVS_WERROR}>:-Werror>)
    set_target_properties(mivs_bindings PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
    foreach(path IN LISTS MIVS_PATHS)
      # the kernel's objects first on the link line: its copies of shared inline code win
      pybind11_add_module(_core_${path} MODULE $<TARGET_OBJECTS:mivs_core_${path}> $<TARGET_OBJECTS:mivs_bindings>
                          cpp/bindings/module.cpp)
      target_link_libraries(_core_${path} PRIVATE Eigen3::Eigen)
      target_include_directories(_core_${path} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
      target_compile_definitions(_core_${path} PRIVATE MIVS_MODULE=_core_${path} MIVS_KERNEL_PATH="${path}")
      target_compile_options(_core_${path} PRIVATE -Wall -Wextra $<$<BOOL:${MIVS_WERROR}>:-Werror>)
      add_custom_command(TARGET _core_${path} POST_BUILD
                         COMMAND ${CMAKE_COMMAND} -E make_directory ${MIVS_CACHE_DIR}
                         COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:_core_${path}> ${MIVS_CACHE_DIR}/)
      install(TARGETS _core_${path} DESTINATION mivs)
    endforeach()
  endif()
endif()

if(MIVS_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  include(GoogleTest)
  foreach(path IN LISTS MIVS_PATHS)
    add_executable(mivs_tests_${path} tests/cpp/test_bspline.cpp tests/cpp/test_mutual_information.cpp)
    target_link_libraries(mivs_tests_${path} PRIVATE mivs_core_${path} GTest::gtest_main)
    target_compile_options(mivs_tests_${path} PRIVATE -Wall -Wextra)
  endforeach()
endif()
