# The embedded elbow model: line-of-action yardstick now, the 3-D FE arm on the FE core.
prestretch_library(arm
  SOURCES line_of_action.cpp
  HEADERS line_of_action.hpp
  PUBLIC_LIBS prestretch::fe prestretch::fe_backend)
