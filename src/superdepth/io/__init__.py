"""File formats beyond images: video (:mod:`superdepth.io.video`) and point clouds (:mod:`superdepth.io.ply`).
Images are read by :func:`superdepth.data.kitti.frames.read_rgb_image` (EXIF orientation, 16-bit PNGs)."""
