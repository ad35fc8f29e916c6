# The embedded elbow model: line-of-action yardstick now, the 3-D FE arm on the FE core.
prestretch_library(arm
  SOURCES line_of_action.cpp geometry.cpp arm_model.cpp arm_files.cpp
  HEADERS line_of_action.hpp arm_model.hpp geometry.hpp arm_files.hpp
  PUBLIC_LIBS prestretch::fe prestretch::fe_backend)
