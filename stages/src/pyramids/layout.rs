//! UV images to and from the models' tensors: resolution, channel order, shape.

use drape_body::uv::{UvImage, resample};
use drape_model::burn::prelude::{Device, Tensor, TensorData};

/// A 512×256 image at the model's resolution (the pyramid's downscale: nearest fill, bicubic, mask).
pub fn at_resolution(img: UvImage, h: usize, w: usize) -> UvImage {
    if (img.height, img.width) == (h, w) {
        img
    } else {
        resample::downscale(&img, h, w)
    }
}

/// `[H, W, C]` → `[C, H, W]`.
pub fn channel_first(img: &UvImage) -> Vec<f32> {
    let (hw, c) = (img.height * img.width, img.channels);
    let mut out = vec![0.0; hw * c];
    for p in 0..hw {
        for k in 0..c {
            out[k * hw + p] = img.data[p * c + k];
        }
    }
    out
}

/// `[C, H, W]` values + `[H, W]` mask → a `UvImage` `[H, W, C]`.
pub fn channel_last(chw: &[f32], mask: &[f32], h: usize, w: usize, c: usize) -> UvImage {
    let hw = h * w;
    let mut img = UvImage::new(h, w, c);
    for p in 0..hw {
        for k in 0..c {
            img.data[p * c + k] = chw[k * hw + p];
        }
    }
    img.mask.copy_from_slice(mask);
    img
}

/// A `[1, C, H, W]` tensor from channel-first values.
pub fn tensor(values: &[f32], shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(values.to_vec(), shape), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_order_round_trips() {
        let mut img = UvImage::new(2, 3, 3);
        img.data.iter_mut().enumerate().for_each(|(i, v)| *v = i as f32);
        img.mask = vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
        let chw = channel_first(&img);
        // Channel 1 of pixel (0, 1) is element 1 * 6 + 1 of the channel-first layout.
        assert_eq!(chw[6 + 1], img.px(0, 1)[1]);
        assert_eq!(channel_last(&chw, &img.mask, 2, 3, 3), img);
    }
}
