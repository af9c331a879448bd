#pragma once
// Image-quality metrics as the NeRF papers report them. Images are float RGB(A) in [0, 1];
// only the first three channels are compared.
#include "core/image.h"
#include "core/loss.h"  // psnr_from_mse

namespace pleno {

// Mean squared error over the RGB channels of two same-sized images.
double image_mse(const ImageF& a, const ImageF& b);
// PSNR of a against b.
inline double image_psnr(const ImageF& a, const ImageF& b) { return psnr_from_mse(image_mse(a, b)); }

// SSIM with an 11x11 Gaussian window (sigma 1.5), K1 = 0.01, K2 = 0.03, data range 1, computed
// per channel over the valid region (no padding) and averaged, as the NeRF evaluation code.
// Images smaller than the window fall back to a window of the image size. Identical images
// give exactly 1.
double image_ssim(const ImageF& a, const ImageF& b);

// Composites straight-alpha RGBA on a background colour; RGB images are returned unchanged
// (as 3 channels).
ImageF composite_on(const ImageF& rgba, float r, float g, float b);

}  // namespace pleno
