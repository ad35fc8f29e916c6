# FE core (fe/), the embedded elbow model (arm/) and the Backend implementations.
add_subdirectory(fe)
