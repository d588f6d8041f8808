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
- tapir_tiny.onnx + tapir_tiny_encoder.onnx: the online TAPIR / BootsTAPIR export's two
  sessions (layout `tapir`) at 64x64 with N = 48 points. The encoder takes `query_points`
  [1, 48, 2] as normalised (y, x) and the query frame's `feature_grid` [1, 8, 8, 4] and
  `hires_feats_grid` [1, 16, 16, 2] and returns `query_feats` [1, 48, 4] (the query points,
  then the grid's mean) and `hires_query_feats` [1, 48, 2]. The step model takes
  `input_frame` [1, 3, 64, 64] in [-1, 1], the query features and `causal_state`
  [1, 1, 48, 2, 2], and returns `tracks` [1, 48, 2] in (x, y) input pixels, `visibles` bool
  [1, 48], `new_causal_state` (the state plus one), `feature_grid` and `hires_feats_grid` (the
  frame's mean everywhere). Each point's track is its query moved right by as many input
  pixels as the state has counted frames, so a test sees the state carry over, and every
  point is visible while the frame's mean is above -0.5 (mid-grey is, black is not).
- cotracker_tiny.onnx: the CoTracker3-online window layout (`window`): `video` float32
  [1, 4, 3, 48, 64] in 0-255 (oldest frame first), `queries` [1, 48, 3] as (t, x, y) input
  pixels, carried `ind` int64 [1] and `coords_predicted` [1, 2, 48, 2]; outputs `pred_tracks`
  [1, 4, 48, 2] (for frame t of the window: the query moved right by ind + 1 pixels and up by
  5 (3 - t) pixels, so only the newest frame's row has no vertical offset),
  `pred_visibility` bool [1, 4, 48] (the newest frame's mean above 64), `o_ind` = ind + 1,
  `o_coords_predicted` = coords_predicted + 1.
- yolo_world_tiny.onnx: the YOLO-World export with run-time text features (layout
  `yolo-world`, wkentaro/yolo-world-onnx's signature): `images` [1, 3, 64, 64] in [0, 1]
  (letterboxed) and `text_features` [1, nc, 8] (nc dynamic); outputs `scores` [1, 4, nc] and
  `boxes` [1, 4, 4] (x0, y0, x1, y1 input pixels, no NMS). Anchor i has the embedding e_i (the
  i-th unit vector of R^8) and a fixed box; its score for class c is e_i . text_features[c]
  times the brightest input value, so a class whose features are e_2 is found at anchor 2's
  box, and a black image finds nothing. yolo_world_tiny.json holds the text features of
  `knob` (e_0), `handle` (2 e_2: the stage normalises it) and the blank class.
- yolo_world_output0_tiny.onnx: the same model with one Ultralytics-style output `output0`
  [1, 4 + nc, 4] (cx, cy, w, h input pixels, then the class scores).
- owlv2_tiny.onnx: the OWLv2 export (layout `owlv2`, the Hugging Face / optimum
  `zero-shot-object-detection` signature): `pixel_values` [1, 3, 64, 64] (CLIP-normalised),
  `input_ids` and `attention_mask` int64 [Q, 16]; outputs `logits` [1, 4, Q] and `pred_boxes`
  [1, 4, 4] (cx, cy, w, h in [0, 1] of the padded square). Query q matches anchor
  input_ids[q, 1] mod 4 (logit 5, else -5), lowered by 4 times the negative part of the
  image's mean, so a black image (mean -1.8 after CLIP normalisation) finds nothing.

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


def tapir(n=48, r=64):
    grid, hires = r // 8, r // 4
    encoder = [
        helper.make_node("ReduceMean", ["feature_grid"], ["grid_mean"], keepdims=0),
        helper.make_node("ReduceMean", ["hires_feats_grid"], ["hires_mean"], keepdims=0),
        const("shape_q2", np.array([1, n, 2], np.int64)),
        helper.make_node("Expand", ["grid_mean", "shape_q2"], ["grid_feats"]),
        helper.make_node("Concat", ["query_points", "grid_feats"], ["query_feats"], axis=2),
        helper.make_node("Expand", ["hires_mean", "shape_q2"], ["hires_query_feats"]),
    ]
    graph = helper.make_graph(
        encoder, "tapir_tiny_encoder",
        [
            helper.make_tensor_value_info("query_points", TensorProto.FLOAT, [1, n, 2]),
            helper.make_tensor_value_info("feature_grid", TensorProto.FLOAT, [1, grid, grid, 4]),
            helper.make_tensor_value_info("hires_feats_grid", TensorProto.FLOAT, [1, hires, hires, 2]),
        ],
        [
            helper.make_tensor_value_info("query_feats", TensorProto.FLOAT, [1, n, 4]),
            helper.make_tensor_value_info("hires_query_feats", TensorProto.FLOAT, [1, n, 2]),
        ],
    )
    save(graph, "tapir_tiny_encoder.onnx", ir_version=10)
    step = [
        helper.make_node("ReduceMean", ["input_frame"], ["frame_mean"], keepdims=0),
        const("grid_shape", np.array([1, grid, grid, 4], np.int64)),
        const("hires_shape", np.array([1, hires, hires, 2], np.int64)),
        helper.make_node("Expand", ["frame_mean", "grid_shape"], ["feature_grid"]),
        helper.make_node("Expand", ["frame_mean", "hires_shape"], ["hires_feats_grid"]),
        const("one_s", np.array(1.0, np.float32)),
        helper.make_node("Add", ["causal_state", "one_s"], ["new_causal_state"]),
        # The frame count: element [0, 0, :, 0, 0] of the new state, as [1, n, 1].
        const("s_start", np.array([0, 0, 0, 0, 0], np.int64)),
        const("s_end", np.array([1, 1, n, 1, 1], np.int64)),
        helper.make_node("Slice", ["new_causal_state", "s_start", "s_end"], ["count5"]),
        const("count_shape", np.array([1, n, 1], np.int64)),
        helper.make_node("Reshape", ["count5", "count_shape"], ["count"]),
        # The query points are (y, x) in [0, 1]: flipped to (x, y) input pixels.
        const("q_start", np.array([0], np.int64)), const("q_end", np.array([2], np.int64)),
        const("axis2", np.array([2], np.int64)),
        helper.make_node("Slice", ["query_feats", "q_start", "q_end", "axis2"], ["query_yx"]),
        helper.make_node("Gather", ["query_yx", "flip"], ["query_xy"], axis=2),
        const("flip", np.array([1, 0], np.int64)),
        const("size", np.array(float(r), np.float32)),
        helper.make_node("Mul", ["query_xy", "size"], ["query_px"]),
        const("rightwards", np.array([1.0, 0.0], np.float32)),
        helper.make_node("Mul", ["count", "rightwards"], ["moved"]),
        helper.make_node("Add", ["query_px", "moved"], ["tracks"]),
        const("visible_above", np.array(-0.5, np.float32)),
        helper.make_node("Greater", ["frame_mean", "visible_above"], ["visible"]),
        const("vis_shape", np.array([1, n], np.int64)),
        helper.make_node("Expand", ["visible", "vis_shape"], ["visibles"]),
        # The query features are inputs the export reads; the hires ones enter with weight 0.
        helper.make_node("ReduceSum", ["hires_query_feats"], ["hires_sum"], keepdims=0),
    ]
    # Constants first (a node's inputs must be produced before it).
    step.sort(key=lambda node: node.op_type != "Constant")
    graph = helper.make_graph(
        step, "tapir_tiny",
        [
            helper.make_tensor_value_info("input_frame", TensorProto.FLOAT, [1, 3, r, r]),
            helper.make_tensor_value_info("query_feats", TensorProto.FLOAT, [1, n, 4]),
            helper.make_tensor_value_info("hires_query_feats", TensorProto.FLOAT, [1, n, 2]),
            helper.make_tensor_value_info("causal_state", TensorProto.FLOAT, [1, 1, n, 2, 2]),
        ],
        [
            helper.make_tensor_value_info("tracks", TensorProto.FLOAT, [1, n, 2]),
            helper.make_tensor_value_info("visibles", TensorProto.BOOL, [1, n]),
            helper.make_tensor_value_info("new_causal_state", TensorProto.FLOAT, [1, 1, n, 2, 2]),
            helper.make_tensor_value_info("feature_grid", TensorProto.FLOAT, [1, grid, grid, 4]),
            helper.make_tensor_value_info("hires_feats_grid", TensorProto.FLOAT, [1, hires, hires, 2]),
        ],
    )
    save(graph, "tapir_tiny.onnx", ir_version=10)


def cotracker(n=48, t=4, h=48, w=64):
    shift = np.zeros((1, t, 1, 2), np.float32)
    shift[0, :, 0, 1] = [-5.0 * (t - 1 - i) for i in range(t)]
    nodes = [
        const("one_i", np.array([1], np.int64)),
        helper.make_node("Add", ["ind", "one_i"], ["o_ind"]),
        const("one_c", np.array(1.0, np.float32)),
        helper.make_node("Add", ["coords_predicted", "one_c"], ["o_coords_predicted"]),
        helper.make_node("Cast", ["o_ind"], ["steps1"], to=TensorProto.FLOAT),
        const("rightwards_c", np.array([1.0, 0.0], np.float32)),
        helper.make_node("Mul", ["steps1", "rightwards_c"], ["moved_c"]),
        const("xy_start", np.array([1], np.int64)), const("xy_end", np.array([3], np.int64)),
        const("axis2_c", np.array([2], np.int64)),
        helper.make_node("Slice", ["queries", "xy_start", "xy_end", "axis2_c"], ["query_xy_c"]),
        helper.make_node("Add", ["query_xy_c", "moved_c"], ["moved_xy"]),
        const("axis1_c", np.array([1], np.int64)),
        helper.make_node("Unsqueeze", ["moved_xy", "axis1_c"], ["moved_xy4"]),
        const("time_shift", shift),
        helper.make_node("Add", ["moved_xy4", "time_shift"], ["pred_tracks"]),
        const("last_start", np.array([t - 1], np.int64)), const("last_end", np.array([t], np.int64)),
        helper.make_node("Slice", ["video", "last_start", "last_end", "axis1_c"], ["newest"]),
        helper.make_node("ReduceMean", ["newest"], ["newest_mean"], keepdims=0),
        const("visible_above_c", np.array(64.0, np.float32)),
        helper.make_node("Greater", ["newest_mean", "visible_above_c"], ["visible_c"]),
        const("vis_shape_c", np.array([1, t, n], np.int64)),
        helper.make_node("Expand", ["visible_c", "vis_shape_c"], ["pred_visibility"]),
    ]
    graph = helper.make_graph(
        nodes, "cotracker_tiny",
        [
            helper.make_tensor_value_info("video", TensorProto.FLOAT, [1, t, 3, h, w]),
            helper.make_tensor_value_info("queries", TensorProto.FLOAT, [1, n, 3]),
            helper.make_tensor_value_info("ind", TensorProto.INT64, [1]),
            helper.make_tensor_value_info("coords_predicted", TensorProto.FLOAT, [1, 2, n, 2]),
        ],
        [
            helper.make_tensor_value_info("pred_tracks", TensorProto.FLOAT, [1, t, n, 2]),
            helper.make_tensor_value_info("pred_visibility", TensorProto.BOOL, [1, t, n]),
            helper.make_tensor_value_info("o_ind", TensorProto.INT64, [1]),
            helper.make_tensor_value_info("o_coords_predicted", TensorProto.FLOAT, [1, 2, n, 2]),
        ],
    )
    save(graph, "cotracker_tiny.onnx", ir_version=10)


WORLD_BOXES = np.array([[[4, 4, 12, 12], [40, 8, 56, 24], [8, 40, 24, 56], [44, 44, 60, 60]]], np.float32)


def yolo_world(dim=8, single_output=False):
    anchors = np.eye(4, dim, dtype=np.float32)  # anchor i: e_i
    b = WORLD_BOXES[0]
    cxcywh = np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2, b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]])[None]
    nodes = [
        const("anchor_embeddings", anchors),
        const("perm", np.array([0, 2, 1], np.int64)),
        helper.make_node("Transpose", ["text_features"], ["text_t"], perm=[0, 2, 1]),
        helper.make_node("MatMul", ["anchor_embeddings", "text_t"], ["similarity"]),
        helper.make_node("ReduceMax", ["images"], ["peak_w"], keepdims=0),
        helper.make_node("Mul", ["similarity", "peak_w"], ["scores"]),
        const("boxes", WORLD_BOXES),
    ]
    nodes = [n for n in nodes if n.output[0] != "perm"]
    inputs = [
        helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64]),
        helper.make_tensor_value_info("text_features", TensorProto.FLOAT, [1, "classes", dim]),
    ]
    if single_output:
        nodes += [
            helper.make_node("Transpose", ["scores"], ["scores_t"], perm=[0, 2, 1]),
            const("boxes_cxcywh", cxcywh.astype(np.float32)),
            helper.make_node("Concat", ["boxes_cxcywh", "scores_t"], ["output0"], axis=1),
        ]
        outputs = [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, "channels", 4])]
        graph = helper.make_graph(nodes, "yolo_world_output0_tiny", inputs, outputs)
        save(graph, "yolo_world_output0_tiny.onnx", ir_version=10)
        return
    outputs = [
        helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, 4, "classes"]),
        helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [1, 4, 4]),
    ]
    graph = helper.make_graph(nodes, "yolo_world_tiny", inputs, outputs)
    save(graph, "yolo_world_tiny.onnx", ir_version=10)
    features = {
        "model": "yolo_world_tiny.onnx (test: the i-th unit vector finds anchor i)",
        "classes": ["knob", "handle", " "],
        "features": [
            [1.0] + [0.0] * (dim - 1),
            [0.0, 0.0, 2.0] + [0.0] * (dim - 3),
            [0.0] * (dim - 1) + [1.0],
        ],
    }
    import json
    with open(os.path.join(OUT, "yolo_world_tiny.json"), "w") as f:
        json.dump(features, f, indent=1)
        f.write("\n")


def owlv2(tokens=16):
    boxes = np.array([[[0.2, 0.2, 0.1, 0.1], [0.5, 0.25, 0.1, 0.1], [0.25, 0.6, 0.2, 0.1], [0.8, 0.8, 0.1, 0.2]]], np.float32)
    nodes = [
        const("tok_start", np.array([1], np.int64)), const("tok_end", np.array([2], np.int64)),
        const("axis1_o", np.array([1], np.int64)),
        helper.make_node("Slice", ["input_ids", "tok_start", "tok_end", "axis1_o"], ["first_token"]),
        const("four", np.array(4, np.int64)),
        helper.make_node("Mod", ["first_token", "four"], ["anchor_of_query"]),
        helper.make_node("Squeeze", ["anchor_of_query", "axis1_o"], ["anchor_q"]),
        const("depth4", np.array(4, np.int64)),
        const("off_on", np.array([-5.0, 5.0], np.float32)),
        helper.make_node("OneHot", ["anchor_q", "depth4", "off_on"], ["qa"], axis=0),
        helper.make_node("Unsqueeze", ["qa", "zero_axis"], ["logits_raw"]),
        const("zero_axis", np.array([0], np.int64)),
        helper.make_node("ReduceMean", ["pixel_values"], ["pixel_mean"], keepdims=0),
        const("zero_f", np.array(0.0, np.float32)),
        helper.make_node("Min", ["pixel_mean", "zero_f"], ["dark"]),
        const("four_f", np.array(4.0, np.float32)),
        helper.make_node("Mul", ["dark", "four_f"], ["penalty"]),
        helper.make_node("Cast", ["attention_mask"], ["mask_f"], to=TensorProto.FLOAT),
        helper.make_node("ReduceSum", ["mask_f"], ["mask_sum"], keepdims=0),
        helper.make_node("Mul", ["mask_sum", "zero_f"], ["mask_zero"]),
        helper.make_node("Add", ["penalty", "mask_zero"], ["shift"]),
        helper.make_node("Add", ["logits_raw", "shift"], ["logits"]),
        const("pred_boxes", boxes),
    ]
    nodes.sort(key=lambda node: node.op_type != "Constant")
    graph = helper.make_graph(
        nodes, "owlv2_tiny",
        [
            helper.make_tensor_value_info("input_ids", TensorProto.INT64, ["queries", tokens]),
            helper.make_tensor_value_info("pixel_values", TensorProto.FLOAT, [1, 3, 64, 64]),
            helper.make_tensor_value_info("attention_mask", TensorProto.INT64, ["queries", tokens]),
        ],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 4, "queries"]),
            helper.make_tensor_value_info("pred_boxes", TensorProto.FLOAT, [1, 4, 4]),
        ],
    )
    save(graph, "owlv2_tiny.onnx", ir_version=10)


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    detic()
    yolo("yolo_wrong_input", "input", 6)
    yolo("yolo_wrong_output", "images", 3)
    migan()
    migan("migan_wrong_mask", TensorProto.FLOAT)
    lama()
    video()
    tapir()
    cotracker()
    yolo_world()
    yolo_world(single_output=True)
    owlv2()
    print("wrote", sorted(os.listdir(OUT)))
