#!/usr/bin/env python3
"""Builds the tiny ONNX models under models/test/ that the test suite loads through ort.

- detic_tiny.onnx: exactly the Detic/Detectron2 instance-segmentation signature the
  `detic` layout expects: input `image` [3, H, W] float32 (dynamic H, W); outputs `boxes`
  [N, 4], `scores` [N], `classes` [N] int64, `masks` [N, 1, 28, 28]. Two fixed instances
  (LVIS class 617 `knob` with a mask lit only in its right half, class 540 `handle`) whose
  scores scale with the brightest input pixel / 255, so a black image detects nothing.
- yolo_wrong_input.onnx: a YOLO-layout model whose input is called `input` (not `images`).
- yolo_wrong_output.onnx: input `images` [1, 3, 64, 64], output `output0` [1, 3, 16]
  (fewer than 4 + 1 channels).
- migan_tiny.onnx: exactly the MI-GAN ONNX pipeline's signature (layout `migan`): inputs
  `image` uint8 [1, 3, H, W] and `mask` uint8 [1, 1, H, W] (255 = known), output `result`
  uint8 [1, 3, H, W], H and W dynamic. It keeps the known pixels and paints every hole in the
  mean colour of the known ones, so a test can tell mask polarity, value range and which crop
  the stage sent.
- lama_tiny.onnx: the LaMa export's signature (layout `lama`): `image` float32
  [1, 3, 512, 512] in [0, 1], `mask` float32 [1, 1, 512, 512] (1 = hole), output `output`
  float32 [1, 3, 512, 512] in 0-255; the same mean-colour fill.
- migan_wrong_mask.onnx: the MI-GAN signature with a float32 `mask` (refused at load, naming
  the tensor).
- video_tiny.onnx: the `video` layout: `frames` uint8 [1, 4, 3, H, W] (oldest first, the
  current frame last), `masks` uint8 [1, 4, 1, H, W] (255 = known), output `result` uint8
  [1, 3, H, W]: the current frame where known, elsewhere the mean of the earlier frames' known
  pixels at the same place (0 where none knew it), so a test can tell the frames' order.

New models are written with IR version 10 and opset 17 (ONNX Runtime 1.31 refuses newer IR
versions).

    python scripts/make_test_models.py   (needs the `onnx` and `numpy` packages)
"""

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(__file__), "..", "models", "test")


def const(name, array):
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(array, name + "_value"))


def save(graph, name, ir_version=8):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="svm make_test_models")
    model.ir_version = ir_version
    onnx.checker.check_model(model)
    onnx.save(model, os.path.join(OUT, name))


def detic():
    boxes = np.array([[100, 80, 180, 160], [300, 200, 420, 230]], np.float32)
    scores = np.array([0.9, 0.8], np.float32)
    classes = np.array([617, 540], np.int64)
    masks = np.zeros((2, 1, 28, 28), np.float32)
    masks[0, 0, :, 14:] = 1.0       # knob: right half -> point at x = 100 + 80 * 0.75 = 160
    masks[1, 0, :, :] = 1.0
    nodes = [
        const("boxes_c", boxes), const("scores_c", scores), const("classes_c", classes),
        const("masks_c", masks), const("inv255", np.array(1.0 / 255.0, np.float32)),
        helper.make_node("ReduceMax", ["image"], ["peak"], keepdims=0),
        helper.make_node("Mul", ["peak", "inv255"], ["gain"]),
        helper.make_node("Mul", ["scores_c", "gain"], ["scores"]),
        helper.make_node("Identity", ["boxes_c"], ["boxes"]),
        helper.make_node("Identity", ["classes_c"], ["classes"]),
        helper.make_node("Identity", ["masks_c"], ["masks"]),
    ]
    graph = helper.make_graph(
        nodes, "detic_tiny",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [3, "height", "width"])],
        [
            helper.make_tensor_value_info("boxes", TensorProto.FLOAT, ["n", 4]),
            helper.make_tensor_value_info("scores", TensorProto.FLOAT, ["n"]),
            helper.make_tensor_value_info("classes", TensorProto.INT64, ["n"]),
            helper.make_tensor_value_info("masks", TensorProto.FLOAT, ["n", 1, 28, 28]),
        ],
    )
    save(graph, "detic_tiny.onnx")


def yolo(name, input_name, out_channels):
    nodes = [
        helper.make_node("ReduceMean", [input_name], ["pooled"], axes=[2, 3], keepdims=0),
        const("w", np.ones((3, out_channels * 16), np.float32)),
        helper.make_node("MatMul", ["pooled", "w"], ["flat"]),
        const("shape", np.array([1, out_channels, 16], np.int64)),
        helper.make_node("Reshape", ["flat", "shape"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes, name,
        [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, out_channels, 16])],
    )
    save(graph, name + ".onnx")


def mean_fill(known, image):
    """Nodes: `filled` = image where known (1.0) else the mean colour of the known pixels."""
    return [
        const("axes_hw", np.array([2, 3], np.int64)),
        const("one", np.array(1.0, np.float32)),
        helper.make_node("Mul", [image, known], ["known_image"]),
        helper.make_node("ReduceSum", ["known_image", "axes_hw"], ["colour_sum"], keepdims=1),
        helper.make_node("ReduceSum", [known, "axes_hw"], ["known_count"], keepdims=1),
        helper.make_node("Max", ["known_count", "one"], ["known_count_1"]),
        helper.make_node("Div", ["colour_sum", "known_count_1"], ["mean_colour"]),
        helper.make_node("Sub", ["one", known], ["hole"]),
        helper.make_node("Mul", ["mean_colour", "hole"], ["hole_fill"]),
        helper.make_node("Add", ["known_image", "hole_fill"], ["filled"]),
    ]


def migan(name="migan_tiny", mask_type=TensorProto.UINT8):
    nodes = [
        helper.make_node("Cast", ["image"], ["image_f"], to=TensorProto.FLOAT),
        helper.make_node("Cast", ["mask"], ["mask_f"], to=TensorProto.FLOAT),
        const("full", np.array(255.0, np.float32)),
        helper.make_node("Equal", ["mask_f", "full"], ["known_b"]),
        helper.make_node("Cast", ["known_b"], ["known"], to=TensorProto.FLOAT),
        *mean_fill("known", "image_f"),
        helper.make_node("Round", ["filled"], ["rounded"]),
        helper.make_node("Cast", ["rounded"], ["result"], to=TensorProto.UINT8),
    ]
    graph = helper.make_graph(
        nodes, name,
        [
            helper.make_tensor_value_info("image", TensorProto.UINT8, [1, 3, "height", "width"]),
            helper.make_tensor_value_info("mask", mask_type, [1, 1, "height", "width"]),
        ],
        [helper.make_tensor_value_info("result", TensorProto.UINT8, [1, 3, "height", "width"])],
    )
    save(graph, name + ".onnx", ir_version=10)


def lama():
    nodes = [
        const("one_l", np.array(1.0, np.float32)),
        helper.make_node("Sub", ["one_l", "mask"], ["known"]),
        *mean_fill("known", "image"),
        const("scale", np.array(255.0, np.float32)),
        helper.make_node("Mul", ["filled", "scale"], ["output"]),
    ]
    graph = helper.make_graph(
        nodes, "lama_tiny",
        [
            helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 512, 512]),
            helper.make_tensor_value_info("mask", TensorProto.FLOAT, [1, 1, 512, 512]),
        ],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 3, 512, 512])],
    )
    save(graph, "lama_tiny.onnx", ir_version=10)


def video(frames=4):
    t_prev = frames - 1
    nodes = [
        helper.make_node("Cast", ["frames"], ["frames_f"], to=TensorProto.FLOAT),
        helper.make_node("Cast", ["masks"], ["masks_f"], to=TensorProto.FLOAT),
        const("full_v", np.array(255.0, np.float32)),
        helper.make_node("Equal", ["masks_f", "full_v"], ["known_vb"]),
        helper.make_node("Cast", ["known_vb"], ["known_v"], to=TensorProto.FLOAT),
        const("start0", np.array([0], np.int64)), const("end_prev", np.array([t_prev], np.int64)),
        const("end_all", np.array([frames], np.int64)), const("axis1", np.array([1], np.int64)),
        helper.make_node("Slice", ["frames_f", "start0", "end_prev", "axis1"], ["prev"]),
        helper.make_node("Slice", ["known_v", "start0", "end_prev", "axis1"], ["prev_known"]),
        helper.make_node("Slice", ["frames_f", "end_prev", "end_all", "axis1"], ["cur5"]),
        helper.make_node("Slice", ["known_v", "end_prev", "end_all", "axis1"], ["cur_known5"]),
        helper.make_node("Squeeze", ["cur5", "axis1"], ["cur"]),
        helper.make_node("Squeeze", ["cur_known5", "axis1"], ["cur_known"]),
        helper.make_node("Mul", ["prev", "prev_known"], ["prev_masked"]),
        helper.make_node("ReduceSum", ["prev_masked", "axis1"], ["prev_sum"], keepdims=0),
        helper.make_node("ReduceSum", ["prev_known", "axis1"], ["prev_count"], keepdims=0),
        const("one_v", np.array(1.0, np.float32)),
        helper.make_node("Max", ["prev_count", "one_v"], ["prev_count_1"]),
        helper.make_node("Div", ["prev_sum", "prev_count_1"], ["prev_mean"]),
        helper.make_node("Mul", ["cur", "cur_known"], ["cur_keep"]),
        helper.make_node("Sub", ["one_v", "cur_known"], ["cur_hole"]),
        helper.make_node("Mul", ["prev_mean", "cur_hole"], ["fill"]),
        helper.make_node("Add", ["cur_keep", "fill"], ["filled_v"]),
        helper.make_node("Round", ["filled_v"], ["rounded_v"]),
        helper.make_node("Cast", ["rounded_v"], ["result"], to=TensorProto.UINT8),
    ]
    graph = helper.make_graph(
        nodes, "video_tiny",
        [
            helper.make_tensor_value_info("frames", TensorProto.UINT8, [1, frames, 3, "height", "width"]),
            helper.make_tensor_value_info("masks", TensorProto.UINT8, [1, frames, 1, "height", "width"]),
        ],
        [helper.make_tensor_value_info("result", TensorProto.UINT8, [1, 3, "height", "width"])],
    )
    save(graph, "video_tiny.onnx", ir_version=10)


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    detic()
    yolo("yolo_wrong_input", "input", 6)
    yolo("yolo_wrong_output", "images", 3)
    migan()
    migan("migan_wrong_mask", TensorProto.FLOAT)
    lama()
    video()
    print("wrote", sorted(os.listdir(OUT)))
