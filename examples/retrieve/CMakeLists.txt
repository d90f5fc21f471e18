add_executable(cadfit-retrieve main.cpp)
target_link_libraries(cadfit-retrieve PRIVATE cadfit_examples_solvers)
