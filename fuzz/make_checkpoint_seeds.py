#!/usr/bin/env python3
"""Write the seeds of fuzz/corpus/checkpoint: mutation programs for
fuzz/fuzz_checkpoint.c (byte 0 the mode, then op, target and parameter
bytes; the op and table numbers below follow the tables in the harness).
Usage: python3 fuzz/make_checkpoint_seeds.py [fuzz/corpus]
"""
import os
import struct
import sys

OUT = os.path.join(sys.argv[1] if len(sys.argv) > 1 else
                   os.path.join(os.path.dirname(__file__), "corpus"), "checkpoint")

(SET_ATTR, DEL_ATTR, DEL_LINK, RESHAPE, SET_ENTRY, _SET_ENTRY2, RETYPE, STORAGE, CONFIG,
 STRING_ATTR, KIND_SWAP, LINK, SWAP, EXTRA) = range(14)
A = {n: i for i, n in enumerate(
    "format_version program program_version kind time step s.t s.step lambda_A lambda_V energy "
    "area_target volume_start volume_end ramp_start ramp_time exact_constraints newton_iters "
    "gmres_iters s.n_factor levels c.n c.t c.step prev_t m.t m.step n_split next_frame next_row "
    "next_checkpoint last_frame_t frames series_bytes cells_bytes".split())}
D = {n: i for i, n in enumerate(
    "s.x triangles kappa H vn gmres_guess f.x support_ptr vid hop phi mu phi_old mloc mold "
    "have_old n_neigh support_updates e centre com mass mass0 n_factor n_solves rng prev_com "
    "frame_times config_ini surface fine cells model run".split())}
# pick_value: k < 64 -> double edge table, 64..127 -> integer edge table
NAN, INF = 0, 1
I_M1, I_2P32P2, I_I64MAX, I_ZERO, I_3 = 64 + 2, 64 + 10, 64 + 11, 64 + 0, 64 + 4


def u16(v):
    return struct.pack("<H", v)


def u32(v):
    return struct.pack("<I", v)


def text(s):
    b = s.encode()
    return u16(len(b)) + b


SEEDS = {
    "unchanged": b"",
    "unchanged_roundtrip": bytes([0x10]),
    "frames_2p32": bytes([0, SET_ATTR, A["frames"], 0, 0, I_2P32P2]),
    "cells_n_nan_f64": bytes([0, SET_ATTR, A["c.n"], 4, 0, NAN]),
    "format_version_array": bytes([0, SET_ATTR, A["format_version"], 0, 9, I_3]),
    "step_i8": bytes([0, SET_ATTR, A["m.step"], 6, 0, I_M1]),
    "program_array": bytes([0, STRING_ATTR, 0, 0, 4]),
    "kind_surface": bytes([0, STRING_ATTR, 2, 4, 0]),
    "kind_vlen": bytes([0, STRING_ATTR, 2, 2, 3]),
    "config_array": bytes([0, CONFIG, 3, 4]) + text(""),
    "config_replaced": bytes([0, CONFIG, 0, 0]) + text("[cells]\nn = 3\neps = 0.2\n"),
    "config_inserted": bytes([0, CONFIG, 2, 0]) + text("[cells]\nmargin = 3\n") + u16(0),
    "config_int": bytes([0, CONFIG, 4, 0]),
    "vid_negative": bytes([0, SET_ENTRY, D["vid"]]) + u32(0) + bytes([0, I_M1]),
    "vid_swapped": bytes([0, SET_ENTRY, D["vid"]]) + u32(5) + bytes([2]),
    "vid_repeated": bytes([0, SET_ENTRY, D["vid"]]) + u32(5) + bytes([1]),
    "support_ptr_flat": bytes([0, SET_ENTRY, D["support_ptr"]]) + u32(1) + bytes([0, I_ZERO]),
    "support_ptr_huge": bytes([0, SET_ENTRY, D["support_ptr"]]) + u32(2) + bytes([0, I_I64MAX]),
    "phi_nan": bytes([0, SET_ENTRY, D["phi"]]) + u32(3) + bytes([0, NAN]),
    "x_inf": bytes([0, SET_ENTRY, D["f.x"]]) + u32(7) + bytes([0, INF]),
    "phi_shorter": bytes([0, RESHAPE, D["phi"], 0, 2, 0]),
    "frame_times_longer": bytes([0, RESHAPE, D["frame_times"], 0, 1, 0]),
    "triangles_rank1": bytes([0, RESHAPE, D["triangles"], 201, 0, 0]),
    "del_cells": bytes([0, DEL_LINK, D["cells"]]),
    "del_support_ptr": bytes([0, DEL_LINK, D["support_ptr"]]),
    "del_kind": bytes([0, DEL_ATTR, A["kind"]]),
    "del_n_split": bytes([0, DEL_ATTR, A["n_split"]]),
    "vid_f64": bytes([0, RETYPE, D["vid"], 4]),
    "phi_i32": bytes([0, RETYPE, D["phi"], 1]),
    "rng_i8": bytes([0, RETYPE, D["rng"], 6]),
    "phi_deflate": bytes([0, STORAGE, D["phi"], 0x0f]),
    "x_bigendian": bytes([0, STORAGE, D["s.x"], 0]) + bytes([STORAGE, D["vid"], 0]),
    "surface_dataset": bytes([0, KIND_SWAP, D["surface"]]),
    "vid_link_hop": bytes([0, LINK, D["vid"], 0, D["hop"]]),
    "surface_external": bytes([0, LINK, D["surface"], 3, D["surface"]]),
    "cells_self_link": bytes([0, LINK, D["cells"], 1, 0]),
    "vid_hop_swapped": bytes([0, SWAP, D["vid"], D["hop"]]),
    "extra_objects": bytes([0x10, EXTRA, 2, 0, EXTRA, 2, 1, EXTRA, 4, 2]),
    "raw_truncated": bytes([15, 0]) + u32(50000),
    "raw_superblock_flip": bytes([15, 0x81]) + u16(8) + bytes([3]),
    "raw_header_bytes": bytes([15, 0x82]) + u16(600) + bytes([4, 0xff, 0xff, 0xff, 0xff]),
}

os.makedirs(OUT, exist_ok=True)
for name, data in SEEDS.items():
    with open(os.path.join(OUT, name), "wb") as f:
        f.write(data)
