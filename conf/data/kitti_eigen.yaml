# KITTI raw with the Eigen splits (docs/kitti.md). The project ships no split files: put the
# standard ones into split_dir. root / split_dir default to $KITTI_RAW / $KITTI_SPLITS.
defaults:
  - default
  - _self_

root: ${oc.env:KITTI_RAW,data/kitti_raw}
split_dir: ${oc.env:KITTI_SPLITS,data/splits/eigen}
