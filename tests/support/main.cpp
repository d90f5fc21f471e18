// The one translation unit that holds Catch2's main (Catch2 2.x); Catch2 3.x brings its own main.
#if defined(CADFIT_CATCH3)
#include <catch2/catch_session.hpp>
int main(int argc, char* argv[]) {
  return Catch::Session().run(argc, argv);
}
#else
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>
#endif
