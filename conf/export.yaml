# `python -m superdepth.export checkpoint=PATH` (console script superdepth-export): ONNX and TorchScript of
# the depth network, each checked against PyTorch before it is reported.
checkpoint: ???
output_dir: exports
# plain: the network alone; flip: inside the flip-augmentation wrapper (image + mirror, blended borders).
variants: [plain, flip]
formats: [onnx, torchscript]
# Traced input size; null: the checkpoint's training resolution (multiples of 32).
height: null
width: null
opset: 17
# The check: random images through the exported file and through PyTorch.
check_batches: 2
atol: 1.0e-4
rtol: 1.0e-3

hydra:
  run:
    dir: ${output_dir}
  output_subdir: null
  job:
    chdir: false
