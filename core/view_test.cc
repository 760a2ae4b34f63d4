#include "core/view.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace mvs2 {
namespace {

View MakeView(const std::string& name, double x) {
  View view;
  view.name = name;
  view.camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  view.pose = Pose::LookAt({x, 0, -3}, {0, 0, 0}, {0, -1, 0});
  view.depth_min = 1;
  view.depth_max = 5;
  return view;
}

TEST(ViewSet, AddFindAndCheck) {
  ViewSet views;
  EXPECT_EQ(views.Add(MakeView("a.png", -1)), 0);
  EXPECT_EQ(views.Add(MakeView("b.png", 0)), 1);
  EXPECT_EQ(views.Add(MakeView("c.png", 1)), 2);
  EXPECT_THROW(views.Add(MakeView("b.png", 2)), Error);
  EXPECT_THROW(views.Add(MakeView("", 2)), Error);
  EXPECT_EQ(views.Find("c.png"), 2);
  EXPECT_EQ(views.Find("d.png"), -1);
  EXPECT_THROW(views.IndexOf("d.png"), Error);
  views[0].neighbors = {1, 2};
  views[1].neighbors = {0};
  EXPECT_NO_THROW(views.Check());
  views[2].neighbors = {2};
  EXPECT_THROW(views.Check(), Error);
  views[2].neighbors = {0, 0};
  EXPECT_THROW(views.Check(), Error);
  views[2].neighbors = {5};
  EXPECT_THROW(views.Check(), Error);
  views[2].neighbors = {};
  views[2].depth_max = 0.5;
  EXPECT_THROW(views.Check(), Error);
}

TEST(View, ProjectionMatrixMapsTheOrigin) {
  const View view = MakeView("a.png", 0);
  const Eigen::Vector3d projected = view.P() * Eigen::Vector4d(0, 0, 0, 1);
  EXPECT_NEAR(projected.x() / projected.z(), 32, 1e-9);
  EXPECT_NEAR(projected.y() / projected.z(), 24, 1e-9);
  EXPECT_NEAR(projected.z(), 3, 1e-9);
}

}  // namespace
}  // namespace mvs2
