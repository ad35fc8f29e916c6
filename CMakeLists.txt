cmake_minimum_required(VERSION 3.25)
project(prestretch VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Surrogate-based calibration of simulation models")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PRESTRETCH_BUILD_TESTS "Build the test suite" ON)
option(PRESTRETCH_BUILD_BENCH "Build the benchmarks in bench/" ON)
option(PRESTRETCH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(PRESTRETCH_SANITIZE)
  # UBSan's null and alignment checks instrument every member access: a third of the build time
  # (rbf.cpp: 49 s against 34 s at -O1 -g1); AddressSanitizer reports null dereferences itself.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=null,alignment
                      -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# Dependencies: all from Debian 12 packages, nothing is downloaded.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(NLopt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(SUNDIALS REQUIRED COMPONENTS kinsol nvecserial)
find_package(CHOLMOD REQUIRED)   # cmake/FindCHOLMOD.cmake, linked against OpenBLAS
find_package(Threads REQUIRED)
find_package(OpenMP COMPONENTS CXX)   # optional: fe_backend/fe/cholmod_solver.cpp

# Every library is included as "<library>/<header>.hpp" from the source root
# (installed below include/prestretch).
function(prestretch_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;HEADERS;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(prestretch_${name} ${ARG_SOURCES})
  add_library(prestretch::${name} ALIAS prestretch_${name})
  target_include_directories(prestretch_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/prestretch>)
  target_link_libraries(prestretch_${name} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE ${ARG_PRIVATE_LIBS})
  target_compile_options(prestretch_${name} PRIVATE -Wall -Wextra)
  set_target_properties(prestretch_${name} PROPERTIES EXPORT_NAME ${name})
  install(TARGETS prestretch_${name} EXPORT prestretchTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  foreach(h ${ARG_HEADERS})
    get_filename_component(dir ${h} DIRECTORY)
    file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(FILES ${h} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/prestretch/${rel})
  endforeach()
endfunction()

add_subdirectory(doe)
add_subdirectory(surrogate)
add_subdirectory(sensitivity)
add_subdirectory(optimizer)
add_subdirectory(fe_backend)
add_subdirectory(study)
add_subdirectory(cli)
add_subdirectory(examples)

if(PRESTRETCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PRESTRETCH_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# Exported CMake package: find_package(prestretch) then link prestretch::doe etc.
include(CMakePackageConfigHelpers)
install(EXPORT prestretchTargets NAMESPACE prestretch::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/prestretch)
configure_package_config_file(cmake/prestretchConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/prestretchConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/prestretch)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/prestretchConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/prestretchConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/prestretchConfigVersion.cmake
              cmake/FindCHOLMOD.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/prestretch)
