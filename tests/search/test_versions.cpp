// The dependency versions a build was configured to test are the ones it compiled against:
// cmake/run_compat.sh builds these tests against each nanoflann and Catch2 that README promises
// and passes the expected version, so a compatibility build cannot silently pick another header.
#include <cadfit/search/kdtree.hpp>

#include <cstdio>

#include "support/catch.hpp"

TEST_CASE("the compiled nanoflann and Catch2 are the versions the build asked for", "[search]") {
  std::printf("nanoflann 0x%x, Catch2 %d\n", static_cast<unsigned>(NANOFLANN_VERSION),
#if defined(CADFIT_CATCH3)
              3
#else
              2
#endif
  );
#if defined(CADFIT_EXPECT_NANOFLANN_VERSION)
  CHECK(NANOFLANN_VERSION == CADFIT_EXPECT_NANOFLANN_VERSION);
#endif
#if defined(CADFIT_EXPECT_CATCH2_MAJOR)
#if defined(CADFIT_CATCH3)
  CHECK(CADFIT_EXPECT_CATCH2_MAJOR == 3);
#else
  CHECK(CADFIT_EXPECT_CATCH2_MAJOR == 2);
#endif
#endif
  // nanoflann 1.4.3 (Debian) reports 0x142; anything older is not supported.
  CHECK(NANOFLANN_VERSION >= 0x142);
}
