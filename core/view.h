// A view is one registered image of a scene as every layer sees it: its name, intrinsics, pose and the depth
// range to search; a ViewSet is a scene's views with each one's selected neighbours.
#pragma once

#include <string>
#include <vector>

#include "core/camera.h"
#include "core/pose.h"

namespace mvs2 {

struct View {
  std::string name;  // image name as stored in the sparse model, e.g. "0001.png" or "sub/0001.jpg"
  Camera camera;
  Pose pose;  // world to camera
  double depth_min = 0.0;
  double depth_max = 0.0;
  std::vector<int> neighbors;  // indices into the owning ViewSet, best first

  bool HasDepthRange() const { return depth_min > 0.0 && depth_max > depth_min; }
  // Projection matrix K [R | t].
  Matrix3x4d P() const { return camera.K() * pose.matrix(); }
};

class ViewSet {
 public:
  ViewSet() = default;
  explicit ViewSet(std::vector<View> views);

  // Appends a view; throws when its name is empty or already present. Returns its index.
  int Add(View view);

  size_t size() const { return views_.size(); }
  bool empty() const { return views_.empty(); }
  View& operator[](size_t i) { return views_[i]; }
  const View& operator[](size_t i) const { return views_[i]; }
  std::vector<View>::const_iterator begin() const { return views_.begin(); }
  std::vector<View>::const_iterator end() const { return views_.end(); }
  const std::vector<View>& views() const { return views_; }

  // Index of the view with this name, or -1.
  int Find(const std::string& name) const;
  // Like Find, but throws naming the image when it is absent.
  int IndexOf(const std::string& name) const;

  // Checks that every view has a depth range and neighbours that are valid, distinct indices other than itself.
  void Check() const;

 private:
  std::vector<View> views_;
};

}  // namespace mvs2
