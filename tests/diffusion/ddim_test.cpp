// DDIM timesteps and steps (diffusers 0.24 conventions).
#include "dragd3d/diffusion/ddim.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

TEST(DDIMScheduler, LeadingSpacingWithOffset) {
  DDIMScheduler s(SchedulerConfig::stable_diffusion());
  s.set_timesteps(50);
  ASSERT_EQ(s.timesteps().size(), 50u);
  EXPECT_EQ(s.timesteps().front(), 981);
  EXPECT_EQ(s.timesteps()[1], 961);
  EXPECT_EQ(s.timesteps().back(), 1);
  s.set_timesteps(3);
  EXPECT_EQ(s.timesteps(), (std::vector<int64_t>{667, 334, 1}));
  EXPECT_THROW(s.set_timesteps(0), InvalidInput);
}

TEST(DDIMScheduler, TrailingAndLinspace) {
  auto c = SchedulerConfig::stable_diffusion();
  c.timestep_spacing = "trailing";
  DDIMScheduler t(c);
  t.set_timesteps(4);
  EXPECT_EQ(t.timesteps(), (std::vector<int64_t>{999, 749, 499, 249}));
  c.timestep_spacing = "linspace";
  DDIMScheduler l(c);
  l.set_timesteps(4);
  EXPECT_EQ(l.timesteps(), (std::vector<int64_t>{999, 666, 333, 0}));
}

TEST(DDIMScheduler, PerfectEpsilonRecoversX0) {
  DDIMScheduler s(SchedulerConfig::stable_diffusion());
  s.set_timesteps(10);
  auto x0 = torch::randn({1, 4, 4, 4}), eps = torch::randn({1, 4, 4, 4});
  const int64_t t = s.timesteps()[0];
  auto zt = s.schedule().add_noise(x0, eps, torch::tensor({t}));
  auto out = s.step(eps, t, zt);
  EXPECT_TRUE(torch::allclose(out.pred_original_sample, x0, 1e-3, 1e-4));
  const int64_t prev = t - 100;
  EXPECT_TRUE(torch::allclose(out.prev_sample, s.schedule().add_noise(x0, eps, torch::tensor({prev})), 1e-3, 1e-4));
}

TEST(DDIMScheduler, VPredictionMatchesEpsilonOfSameModel) {
  auto ce = SchedulerConfig::stable_diffusion();
  auto cv = ce;
  cv.prediction_type = "v_prediction";
  DDIMScheduler e(ce), v(cv);
  e.set_timesteps(20);
  v.set_timesteps(20);
  auto x0 = torch::randn({1, 4, 4, 4}), eps = torch::randn({1, 4, 4, 4});
  const int64_t t = 501;
  auto tt = torch::tensor({t});
  auto zt = e.schedule().add_noise(x0, eps, tt);
  auto vel = e.schedule().get_velocity(x0, eps, tt);
  EXPECT_TRUE(torch::allclose(e.step(eps, t, zt).prev_sample, v.step(vel, t, zt).prev_sample, 1e-3, 1e-4));
}

}  // namespace
}  // namespace dragd3d
