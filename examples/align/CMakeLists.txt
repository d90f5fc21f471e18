add_executable(cadfit-align main.cpp)
target_link_libraries(cadfit-align PRIVATE cadfit_examples_solvers)
