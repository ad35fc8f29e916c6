# The embedded elbow model: line-of-action yardstick now, the 3-D FE arm on the FE core.
prestretch_library(arm
  SOURCES line_of_action.cpp geometry.cpp arm_model.cpp protocol.cpp scenarios.cpp arm_backend.cpp arm_files.cpp
  HEADERS line_of_action.hpp arm_model.hpp geometry.hpp protocol.hpp scenarios.hpp arm_backend.hpp arm_files.hpp
  PUBLIC_LIBS prestretch::fe prestretch::fe_backend)
