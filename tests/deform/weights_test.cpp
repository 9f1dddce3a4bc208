// Per-face weights from the mode table, overrides and the rigidity mask (DESIGN §1.3).
#include "dragd3d/deform/weights.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"

namespace dragd3d {
namespace {

TEST(Weights, ModeTable) {
  const RegWeights d = mode_weights(DeformMode::Default), s = mode_weights(DeformMode::Stretch),
                   r = mode_weights(DeformMode::Rotation);
  EXPECT_EQ(d.a, 0.6);
  EXPECT_EQ(d.b, 0.12);
  EXPECT_EQ(d.c, 0);
  EXPECT_EQ(d.d, 0);
  EXPECT_EQ(s.a, 100);
  EXPECT_EQ(s.b, 1);
  EXPECT_EQ(s.c, 0);
  EXPECT_EQ(s.d, 100);
  EXPECT_EQ(r.a, 5);
  EXPECT_EQ(r.b, 100);
  EXPECT_EQ(r.c, 100);
  EXPECT_EQ(r.d, 0);
  EXPECT_EQ(parse_deform_mode("stretch"), DeformMode::Stretch);
  EXPECT_THROW(parse_deform_mode("stretchy"), InvalidInput);
}

TEST(Weights, OverridesThenMaskOnTop) {
  WeightSettings s;
  s.mode = DeformMode::Stretch;
  s.b = 2.0;  // global
  FaceWeightOverride o;
  o.faces = {11, 99};  // 99 is outside the ROI: ignored
  o.a = 7.0;
  o.c = 3.0;
  s.overrides.push_back(o);
  const std::vector<int> roi = {10, 11, 12};
  const FaceWeights w = face_weights(s, roi, {12, 12, 50});
  EXPECT_EQ(w.a[0], 100);
  EXPECT_EQ(w.a[1], 7);
  EXPECT_EQ(w.c[1], 3);
  EXPECT_EQ(w.b[0], 2);
  EXPECT_EQ(w.b[2], 2 + 100);  // rigidity mask adds b once, even if listed twice
  EXPECT_EQ(w.d[2], 100);
  EXPECT_EQ(w.num_rigid(), 1);
  EXPECT_EQ(w.rigid_c, 100);
}

}  // namespace
}  // namespace dragd3d
