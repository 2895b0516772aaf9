#pragma once
// The rig's default AVM for the detectors: the surround look-up table and the same geometry as
// the perception module's AvmFrame. Shared by `valet detect` (recordings) and `valet sim park
// --bay cameras` (live renders).
#include <map>
#include <string>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"
#include "valet/perception/avm_frame.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"

namespace valet::cli {

struct AvmSource {
  surround::AvmGeometry geometry;
  surround::Lut lut;
  perception::AvmFrame frame;

  // `images` by camera name; `frame_index` names the frame in the error for a missing camera.
  cv::Mat render(const std::map<std::string, cv::Mat>& images, int frame_index) const;
};

// `extent_scale` widens the rig's default AVM (same pixel size, coarser resolution): the
// simulated passenger lots put bay entrances just beyond the default 10 m x 10 m.
AvmSource make_avm(const camera::Rig& rig, double extent_scale = 1.0);
AvmSource make_avm(const camera::Rig& rig, const surround::AvmGeometry& geometry);

}  // namespace valet::cli
