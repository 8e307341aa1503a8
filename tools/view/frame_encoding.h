#pragma once
// The image formats `tierflow view` sends: JPEG for interactive frames (small and fast to encode,
// through libjpeg-turbo's TurboJPEG API), PNG for the still (lossless, the same bytes
// `tierflow render -o view.png` writes, through host/io/image_io.h).

#include <cstdint>
#include <vector>

#include "host/core/image.h"

namespace tierflow::view {

/// A JPEG of 8-bit straight-alpha RGBA pixels composited over black (JPEG has no alpha; the
/// page's canvas is black). `quality` in [1, 100].
std::vector<uint8_t> encodeJpeg(const EncodedImage &image, int quality = 85);
/// The PNG file of 8-bit RGBA pixels, straight alpha kept.
std::vector<uint8_t> encodePng(const EncodedImage &image);

}  // namespace tierflow::view
