file(GLOB command_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(prestretch main.cpp ${command_sources})
target_include_directories(prestretch PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(prestretch PRIVATE -Wall -Wextra)
# Libraries the subcommands use; each area appends its own.
target_link_libraries(prestretch PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json prestretch::doe prestretch::surrogate prestretch::study prestretch::sensitivity prestretch::optimizer prestretch::fe_backend prestretch::backends prestretch::fe prestretch::arm)
install(TARGETS prestretch RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
