// The RT loop's header stays free of the configuration and of JSON: RtLoop gets a plain
// parameters struct (RtLoopParams), as SafetyMachine gets its Params.
#include <gtest/gtest.h>

#include "rigdrive/daemon/rt_loop.hpp"

#if defined(NLOHMANN_JSON_VERSION_MAJOR) || defined(INCLUDE_NLOHMANN_JSON_FWD_HPP_)
#error "rt_loop.hpp must not include nlohmann/json (directly or through config.hpp)"
#endif

TEST(RtHeader, ParamsArePlainValues) {
  const rigdrive::daemon::RtLoopParams p;
  EXPECT_GT(p.period_ns, 0);
  EXPECT_LE(p.collect_ns, p.period_ns);
}
