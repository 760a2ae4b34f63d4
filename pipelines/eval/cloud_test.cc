#include "pipelines/eval/cloud.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace eval {
namespace {

// A dense grid on the plane z = 0: spacing s over [0, size)^2.
std::vector<Eigen::Vector3f> PlaneGrid(int n, double size) {
  std::vector<Eigen::Vector3f> points;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) points.emplace_back(size * i / n, size * j / n, 0.0f);
  return points;
}

std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(EvalCloud, TruthAgainstItselfIsPerfect) {
  const std::vector<Eigen::Vector3f> gt = PlaneGrid(200, 1.0);
  const CloudEvalResult r = EvaluateCloud(gt, gt, CloudEvalOptions());
  EXPECT_EQ(r.accuracy_mean, 0);
  EXPECT_EQ(r.accuracy_median, 0);
  EXPECT_EQ(r.completeness_mean, 0);
  EXPECT_EQ(r.overall, 0);
  ASSERT_EQ(r.scores.size(), 4u);
  for (const TauScore& s : r.scores) {
    EXPECT_EQ(s.precision, 1);
    EXPECT_EQ(s.recall, 1);
    EXPECT_EQ(s.fscore, 1);
  }
  EXPECT_NEAR(r.diagonal, std::sqrt(2.0) * 199 / 200, 1e-6);
  EXPECT_NEAR(r.scores[0].tau, 0.002 * r.diagonal, 1e-12);
}

TEST(EvalCloud, ShiftedCloudGivesTheOffset) {
  const std::vector<Eigen::Vector3f> gt = PlaneGrid(300, 1.0);
  std::vector<Eigen::Vector3f> pred;
  const float offset = 0.0125f;
  for (const Eigen::Vector3f& p : gt) pred.push_back(p + Eigen::Vector3f(0, 0, offset));
  CloudEvalOptions options;
  options.taus = {0.01, 0.02};
  const CloudEvalResult r = EvaluateCloud(gt, pred, options);
  EXPECT_NEAR(r.accuracy_mean, offset, 1e-7);
  EXPECT_NEAR(r.accuracy_median, offset, 1e-7);
  EXPECT_NEAR(r.completeness_mean, offset, 1e-7);
  EXPECT_NEAR(r.overall, offset, 1e-7);
  EXPECT_EQ(r.scores[0].fscore, 0);  // 0.0125 is beyond 0.01
  EXPECT_EQ(r.scores[1].fscore, 1);
}

TEST(EvalCloud, GaussianNoiseGivesItsExpectedAccuracy) {
  // Dense truth (spacing 0.002) and noise sigma 0.02 >> spacing: the distance to the truth is |N(0, sigma)| along
  // the normal, mean sigma sqrt(2 / pi), median 0.6745 sigma. Points near the border are left out.
  const std::vector<Eigen::Vector3f> gt = PlaneGrid(500, 1.0);
  const double sigma = 0.02;
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<Eigen::Vector3f> pred;
  for (size_t k = 0; k < gt.size(); k += 3) {
    const Eigen::Vector3f& p = gt[k];
    if (p.x() < 0.1 || p.x() > 0.9 || p.y() < 0.1 || p.y() > 0.9) continue;
    pred.push_back(p + Eigen::Vector3f(noise(test::Rng()), noise(test::Rng()), noise(test::Rng())));
  }
  ASSERT_GT(pred.size(), 40000u);
  CloudEvalOptions options;
  options.taus = {sigma};
  const CloudEvalResult r = EvaluateCloud(gt, pred, options);
  EXPECT_NEAR(r.accuracy_mean, sigma * std::sqrt(2.0 / M_PI), 0.02 * sigma);
  EXPECT_NEAR(r.accuracy_median, 0.6745 * sigma, 0.03 * sigma);
  EXPECT_NEAR(r.scores[0].precision, 0.6827, 0.01);  // P(|N| < sigma)
}

TEST(EvalCloud, CropKeepsOnlyTheBox) {
  std::vector<Eigen::Vector3f> gt = PlaneGrid(100, 1.0);
  std::vector<Eigen::Vector3f> pred = gt;
  pred.emplace_back(5, 5, 5);  // an outlier outside the box
  CloudEvalOptions options;
  options.crop = true;
  options.bbox = ParseBox("-0.1,-0.1,-0.1, 1.1,1.1,0.1");
  const CloudEvalResult r = EvaluateCloud(gt, pred, options);
  EXPECT_EQ(r.num_pred_cropped, 1u);
  EXPECT_EQ(r.accuracy_mean, 0);
  const CloudEvalResult uncropped = EvaluateCloud(gt, pred, CloudEvalOptions());
  EXPECT_GT(uncropped.accuracy_mean, 0);
  EXPECT_NE(ErrorOf([] { ParseBox("1,2,3"); }).find("needs 6"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseBox("0,0,0,1,x,1"); }).find("'x' is not a number"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseBox("0,0,0,1,-1,1"); }).find("min must be below"), std::string::npos);
  options.bbox = ParseBox("10,10,10,11,11,11");
  EXPECT_NE(ErrorOf([&] { EvaluateCloud(gt, pred, options); }).find("inside the crop box"), std::string::npos);
}

TEST(EvalCloud, QuarterMillionPointsTakeSeconds) {
  const std::vector<Eigen::Vector3f> gt = PlaneGrid(500, 1.0);
  std::vector<Eigen::Vector3f> pred;
  for (const Eigen::Vector3f& p : gt) pred.push_back(p + Eigen::Vector3f(0.0003f, 0.0002f, 0.001f));
  const auto start = std::chrono::steady_clock::now();
  const CloudEvalResult r = EvaluateCloud(gt, pred, CloudEvalOptions());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_NEAR(r.accuracy_median, std::sqrt(0.0003 * 0.0003 + 0.0002 * 0.0002 + 0.001 * 0.001), 1e-6);
  EXPECT_LT(seconds, 20.0) << "250k x 250k points should take seconds with a k-d tree";
  std::cout << "eval of 250k vs 250k points: " << seconds << " s" << std::endl;
}

class EvalCloudFiles : public ::testing::Test {
 protected:
  void Write(const std::string& name, const std::string& contents) {
    std::ofstream out(dir_ / name, std::ios::binary);
    out << contents;
  }
  test::TempDir dir_;
};

TEST_F(EvalCloudFiles, ReadsColmapAndAsciiPlys) {
  std::vector<FusedPoint> fused(3);
  for (int k = 0; k < 3; ++k) fused[k].xyz = Eigen::Vector3f(k, 2 * k, 3 * k);
  colmap::WriteFusedPly(dir_ / "fused.ply", fused);
  const std::vector<Eigen::Vector3f> a = ReadPointCloud(dir_ / "fused.ply");
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(a[2], Eigen::Vector3f(2, 4, 6));
  Write("ascii.ply",
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        "property float intensity\nend_header\n1 2 3 0.5\n4 5 6 0.25\n");
  const std::vector<Eigen::Vector3f> b = ReadPointCloud(dir_ / "ascii.ply");
  ASSERT_EQ(b.size(), 2u);
  EXPECT_EQ(b[1], Eigen::Vector3f(4, 5, 6));
  const CloudEvalResult r = EvaluateCloudFiles(dir_ / "fused.ply", dir_ / "fused.ply", CloudEvalOptions());
  EXPECT_EQ(r.scores[0].fscore, 1);
  EXPECT_NE(FormatCloudTable(r).find("F-score"), std::string::npos);
  EXPECT_NE(CloudEvalJson(r).find("\"fscore\": 1"), std::string::npos);
}

TEST_F(EvalCloudFiles, BadPlysGiveClearErrors) {
  Write("text.ply", "hello, I am not a point cloud\n");
  Write("faces.ply", "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n");
  Write("empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
  Write("colors.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty uchar red\nend_header\n7\n");
  EXPECT_NE(ErrorOf([&] { ReadPointCloud(dir_ / "missing.ply"); }).find("does not exist"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadPointCloud(dir_ / "text.ply"); }).find("is not a PLY file"), std::string::npos);
  const std::string faces = ErrorOf([&] { ReadPointCloud(dir_ / "faces.ply"); });
  EXPECT_TRUE(faces.find("not a point cloud") != std::string::npos || faces.find("PLY header") != std::string::npos)
      << faces;
  EXPECT_NE(ErrorOf([&] { ReadPointCloud(dir_ / "empty.ply"); }).find("is empty"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadPointCloud(dir_ / "colors.ply"); }).find("no vertex property 'x'"), std::string::npos);
  EXPECT_NE(ErrorOf([] { EvaluateCloud({}, {Eigen::Vector3f::Zero()}, CloudEvalOptions()); }).find("ground-truth cloud is empty"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { EvaluateCloud({Eigen::Vector3f::Zero()}, {}, CloudEvalOptions()); }).find("predicted cloud is empty"),
            std::string::npos);
}

}  // namespace
}  // namespace eval
}  // namespace mvs2
