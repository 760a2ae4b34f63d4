#include "core/view.h"

#include <algorithm>

#include "core/error.h"

namespace mvs2 {

ViewSet::ViewSet(std::vector<View> views) {
  for (View& view : views) Add(std::move(view));
}

int ViewSet::Add(View view) {
  MVS2_CHECK(!view.name.empty(), "view " << views_.size() << " has an empty image name");
  MVS2_CHECK(Find(view.name) < 0, "image '" << view.name << "' appears twice in the view set");
  views_.push_back(std::move(view));
  return static_cast<int>(views_.size()) - 1;
}

int ViewSet::Find(const std::string& name) const {
  for (size_t i = 0; i < views_.size(); ++i) {
    if (views_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

int ViewSet::IndexOf(const std::string& name) const {
  const int index = Find(name);
  MVS2_CHECK(index >= 0, "image '" << name << "' is not in the view set (" << views_.size() << " views)");
  return index;
}

void ViewSet::Check() const {
  for (size_t i = 0; i < views_.size(); ++i) {
    const View& view = views_[i];
    MVS2_CHECK(view.HasDepthRange(), "image '" << view.name << "': invalid depth range [" << view.depth_min << ", "
                                               << view.depth_max << "]");
    std::vector<int> seen;
    for (int n : view.neighbors) {
      MVS2_CHECK(n >= 0 && n < static_cast<int>(views_.size()) && n != static_cast<int>(i),
                 "image '" << view.name << "': invalid neighbour index " << n);
      MVS2_CHECK(std::find(seen.begin(), seen.end(), n) == seen.end(),
                 "image '" << view.name << "': neighbour '" << views_[n].name << "' listed twice");
      seen.push_back(n);
    }
  }
}

}  // namespace mvs2
