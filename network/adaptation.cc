#include "network/adaptation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

#include "core/error.h"
#include "network/checkpoint.h"

namespace mvs2 {
namespace network {
namespace {

// Planar float crop of an 8-bit RGB image.
ColourMap Crop(const RgbImage& image, int x0, int y0, int width, int height) {
  ColourMap out(width, height);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c)
      for (int ch = 0; ch < 3; ++ch) out.at(r, c, ch) = image.at(y0 + r, x0 + c, ch) / 255.0f;
  return out;
}

}  // namespace

void AdaptationOptions::Check() const {
  MVS2_CHECK(iterations >= 1, "AdaptationOptions.iterations must be positive, got " << iterations);
  MVS2_CHECK(crop_width >= 36 && crop_height >= 36 && crop_width % 4 == 0 && crop_height % 4 == 0,
             "AdaptationOptions crop must be at least 36x36 and a multiple of 4, got " << crop_width << "x"
                                                                                       << crop_height);
  MVS2_CHECK(std::isfinite(learning_rate) && learning_rate > 0.0,
             "AdaptationOptions.learning_rate must be positive, got " << learning_rate);
  loss.Check();
}

AdaptationReport AdaptModel(const std::string& checkpoint_path, const std::vector<View>& views,
                            const std::vector<RgbImage>& images, const AdaptationOptions& options,
                            const std::string& output_path) {
  const auto start = std::chrono::steady_clock::now();
  options.Check();
  MVS2_CHECK_EQ(views.size(), images.size(), "adaptation: one image per view");
  TrainerOptions trainer_options;
  try {
    trainer_options.network = NetworkOptions::FromText(ReadCheckpointFile(checkpoint_path).options_text);
  } catch (const Error& e) {
    MVS2_THROW("adaptation: checkpoint " << checkpoint_path << ": " << e.what());
  }
  trainer_options.loss = options.loss;
  trainer_options.learning_rate = options.learning_rate;
  trainer_options.lr_decay = 1.0;
  trainer_options.device = options.device;
  trainer_options.num_threads = options.num_threads;
  trainer_options.seed = options.seed;
  const int group_size = trainer_options.network.num_views;

  std::vector<int> references;
  int width = 0, height = 0;
  for (size_t i = 0; i < views.size(); ++i) {
    const View& view = views[i];
    MVS2_CHECK(view.HasDepthRange(), "adaptation: view '" << view.name << "' has no depth range");
    MVS2_CHECK(view.camera.IsPinholeFamily() && view.camera.width() == images[i].width() &&
                   view.camera.height() == images[i].height(),
               "adaptation: view '" << view.name << "' has camera " << view.camera.ToString() << " for a "
                                    << images[i].width() << "x" << images[i].height() << " image");
    for (int n : view.neighbors) {
      MVS2_CHECK(n >= 0 && n < static_cast<int>(views.size()) && n != static_cast<int>(i),
                 "adaptation: view '" << view.name << "' has a bad neighbour index " << n);
    }
    if (static_cast<int>(view.neighbors.size()) >= group_size - 1) references.push_back(static_cast<int>(i));
    width = i == 0 ? images[i].width() : std::min(width, images[i].width());
    height = i == 0 ? images[i].height() : std::min(height, images[i].height());
  }
  MVS2_CHECK(!references.empty(), "adaptation: no view has the " << group_size - 1 << " neighbours a group needs");
  const int crop_w = std::min(options.crop_width, width / 4 * 4);
  const int crop_h = std::min(options.crop_height, height / 4 * 4);
  CheckTrainingSize(trainer_options.network, crop_w, crop_h);

  Trainer trainer(trainer_options);
  trainer.LoadWeights(checkpoint_path);
  std::mt19937_64 rng(options.seed);
  std::vector<int> order;
  AdaptationReport report;
  for (int step = 0; step < options.iterations; ++step) {
    if (order.empty()) {
      order = references;
      std::shuffle(order.begin(), order.end(), rng);
    }
    const int ref_index = order.back();
    order.pop_back();
    const View& ref = views[ref_index];
    std::vector<int> members{ref_index};
    members.insert(members.end(), ref.neighbors.begin(), ref.neighbors.begin() + (group_size - 1));
    TrainingGroup group;
    Eigen::Vector3d centre_point = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < members.size(); ++k) {
      const View& view = views[members[k]];
      const RgbImage& image = images[members[k]];
      int x0 = 0, y0 = 0;
      if (k == 0) {
        x0 = std::uniform_int_distribution<int>(0, image.width() - crop_w)(rng);
        y0 = std::uniform_int_distribution<int>(0, image.height() - crop_h)(rng);
        const Eigen::Vector2d centre(x0 + 0.5 * crop_w, y0 + 0.5 * crop_h);
        centre_point =
            view.pose.inverse().apply(view.camera.unproject(centre, std::sqrt(view.depth_min * view.depth_max)));
      } else {
        // Sources are cropped around where the reference crop's centre lands, so the crops overlap.
        const Eigen::Vector3d x = view.pose.apply(centre_point);
        Eigen::Vector2d uv(0.5 * image.width(), 0.5 * image.height());
        if (x.z() > 0.0) uv = view.camera.project(x);
        x0 = std::clamp(static_cast<int>(std::lround(uv.x() - 0.5 * crop_w)), 0, image.width() - crop_w);
        y0 = std::clamp(static_cast<int>(std::lround(uv.y() - 0.5 * crop_h)), 0, image.height() - crop_h);
      }
      TrainingView out;
      out.name = view.name;
      out.camera = Camera::Pinhole(crop_w, crop_h, view.camera.fx(), view.camera.fy(), view.camera.cx() - x0,
                                   view.camera.cy() - y0);
      out.pose = view.pose;
      out.depth_min = view.depth_min;
      out.depth_max = view.depth_max;
      out.image = Crop(image, x0, y0, crop_w, crop_h);
      group.views.push_back(std::move(out));
    }
    report.losses.push_back(trainer.Step(group));
  }
  trainer.ExportCheckpoint(output_path);
  report.iterations = options.iterations;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace network
}  // namespace mvs2
