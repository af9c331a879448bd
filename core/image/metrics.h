#pragma once
// Image-quality metrics as the NeRF papers report them. Images are float RGB(A) in [0, 1];
// only the first three channels are compared.
#include "core/image/image.h"

namespace pleno {

// PSNR in dB of a signal with the given peak value: 10 log10(peak^2 / mse). Returns +inf when
// mse == 0 (identical signals) and NaN for a negative or NaN mse; reports that need a finite
// number cap it themselves (see psnr_for_report).
double psnr_from_mse(double mse, double peak = 1.0);
// PSNR capped at 100 dB (NaN stays NaN) for CSV/JSON, which cannot hold inf.
double psnr_for_report(double psnr_db);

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
