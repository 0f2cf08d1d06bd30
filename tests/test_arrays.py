import numpy as np
import pytest
from pydantic import ValidationError

from shapegrasp.schemas import PointCloud, RGBDFrame
from shapegrasp.schemas.arrays import decode_array, encode_array


def test_array_round_trips_through_json_with_dtype_and_shape():
    points = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    cloud = PointCloud(points=points, normals=points / np.linalg.norm(points, axis=1)[:, None])
    back = PointCloud.model_validate_json(cloud.model_dump_json())
    assert back.points.dtype == np.float32
    assert back.points.shape == (100, 3)
    np.testing.assert_array_equal(back.points, points)
    np.testing.assert_allclose(back.normals, cloud.normals)


def test_wire_form_is_dtype_shape_and_base64_data():
    encoded = encode_array(np.arange(6, dtype=np.int32).reshape(2, 3))
    assert encoded["dtype"] == "int32"
    assert encoded["shape"] == [2, 3]
    np.testing.assert_array_equal(decode_array(encoded), np.arange(6).reshape(2, 3))


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        (np.full((2, 3), np.nan), "NaN or inf"),
        (np.array([[0.0, 0.0, np.inf]]), "NaN or inf"),
        (np.zeros((4, 2)), "does not match ('N', 3)"),
        (np.zeros((4, 3), dtype=np.int64), "dtype int64 is not one of"),
        ("not an array", "expected an array"),
    ],
)
def test_bad_arrays_are_rejected_with_a_message_naming_the_field(points, expected):
    with pytest.raises(ValidationError) as error:
        PointCloud(points=points)
    assert error.value.errors()[0]["loc"] == ("points",)
    assert expected in str(error.value)


@pytest.mark.parametrize(
    ("encoded", "expected"),
    [
        ({"dtype": "float32", "shape": [2, 3]}, "lacks ['data']"),
        ({"dtype": "complex64", "shape": [1, 3], "data": ""}, "dtype 'complex64'"),
        ({"dtype": "float32", "shape": [1, 3], "data": "%%%"}, "not valid base64"),
        ({"dtype": "float32", "shape": [2, 3], "data": "AAAA"}, "holds 3 bytes"),
        ({"dtype": "float32", "shape": [-1, 3], "data": ""}, "non-negative integers"),
        ({"dtype": "float32", "shape": [10**9, 3], "data": ""}, "exceeds the limit"),
    ],
)
def test_malformed_wire_arrays_are_rejected(encoded, expected):
    with pytest.raises(ValidationError, match="points") as error:
        PointCloud.model_validate({"points": encoded})
    assert expected in str(error.value)


def test_normals_must_match_points():
    with pytest.raises(ValidationError, match="normals shape"):
        PointCloud(points=np.zeros((3, 3)), normals=np.zeros((2, 3)))


def test_depth_may_hold_nan_where_nothing_was_measured_but_images_must_fit_intrinsics():
    intrinsics = {"width": 4, "height": 2, "fx": 2.0, "fy": 2.0, "cx": 2.0, "cy": 1.0}
    depth = np.full((2, 4), np.nan, dtype=np.float32)
    frame = RGBDFrame(depth=depth, intrinsics=intrinsics, camera_pose={})
    assert np.isnan(RGBDFrame.model_validate_json(frame.model_dump_json()).depth).all()
    with pytest.raises(ValidationError, match="depth is 3×2 pixels but the intrinsics say 4×2"):
        RGBDFrame(depth=np.zeros((2, 3), np.float32), intrinsics=intrinsics, camera_pose={})
