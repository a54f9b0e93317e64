# The key of the extension modules' build cache: a hash of everything that goes into them
# (sources, headers, build files, compiler, flags, Python, pybind11 and Eigen versions), so a
# module is reused only when building it again would compile the same inputs the same way.
function(mivs_module_cache_key out_var)
  file(GLOB_RECURSE _inputs LIST_DIRECTORIES false
       ${PROJECT_SOURCE_DIR}/cpp/*.cpp ${PROJECT_SOURCE_DIR}/cpp/*.hpp ${PROJECT_SOURCE_DIR}/cmake/*.cmake)
  list(APPEND _inputs ${PROJECT_SOURCE_DIR}/CMakeLists.txt)
  list(SORT _inputs)
  string(TOUPPER "${CMAKE_BUILD_TYPE}" _type)
  set(_text "${CMAKE_CXX_COMPILER} ${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}\n"
            "${CMAKE_BUILD_TYPE} ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_type}} ${CMAKE_SHARED_LINKER_FLAGS}\n"
            "${CMAKE_MODULE_LINKER_FLAGS} ${MIVS_SANITIZE} ${MIVS_WERROR}\n"
            "${Python_EXECUTABLE} ${Python_VERSION} ${Python_SOABI} pybind11 ${pybind11_VERSION}\n"
            "eigen ${Eigen3_VERSION} ${EIGEN3_INCLUDE_DIR}\n")
  foreach(_file IN LISTS _inputs)
    file(SHA256 ${_file} _hash)
    file(RELATIVE_PATH _rel ${PROJECT_SOURCE_DIR} ${_file})
    string(APPEND _text "${_rel} ${_hash}\n")
  endforeach()
  string(SHA256 _key "${_text}")
  string(SUBSTRING ${_key} 0 16 _key)
  set(${out_var} ${_key} PARENT_SCOPE)
endfunction()
