"""FKT/IKT of the Mikron UCP 710 A/C table (ARCHITECTURE.md convention:
p_m = pivot + R_x(A) R_z(C) (workpiece_origin + p_w), tool along machine +Z,
u_w = (sin A sin C, sin A cos C, cos A))."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import oga_rs
from oga_rs import kinematics

M = oga_rs.Machine.mikron_ucp710()
A_LO, A_HI = M.data["kinematics"]["a_range"]


def axis(a_deg, c_deg):
    a, c = math.radians(a_deg), math.radians(c_deg)
    return [math.sin(a) * math.sin(c), math.sin(a) * math.cos(c), math.cos(a)]


def test_tool_axis_formula_of_architecture_md():
    """FKT gives u_w = (sin A sin C, sin A cos C, cos A) (ARCHITECTURE.md)."""
    q = np.array([[1.0, 2.0, 3.0, -35.0, 77.0], [0, 0, 0, 20.0, -150.0]])
    w = M.fkt(q)
    for row, (a, c) in zip(w, [(-35.0, 77.0), (20.0, -150.0)]):
        np.testing.assert_allclose(row[3:], axis(a, c), atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-300, 300),
            st.floats(-300, 300),
            st.floats(-200, 200),
            st.floats(A_LO, A_HI),
            st.floats(-720, 720),
        ),
        min_size=1,
        max_size=20,
    )
)
def test_round_trip_fkt_ikt(poses):
    """FKT(IKT(x)) = x: 1e-9 mm on C_L, 1e-12 on u (ARCHITECTURE.md convention)."""
    cl_u = np.array([[x, y, z, *axis(a, c)] for x, y, z, a, c in poses])
    q = kinematics.ikt(M, cl_u)
    assert q.shape == (len(poses), 5)
    back = kinematics.fkt(M, q)
    np.testing.assert_allclose(back[:, :3], cl_u[:, :3], atol=1e-9, rtol=0)
    np.testing.assert_allclose(back[:, 3:], cl_u[:, 3:], atol=1e-12, rtol=0)
    assert np.all(q[:, 3] >= A_LO - 1e-9) and np.all(q[:, 3] <= A_HI + 1e-9)


def test_machine_methods_delegate():
    cl_u = np.array([[1.0, 2.0, 3.0, *axis(-10.0, 30.0)]])
    np.testing.assert_allclose(M.fkt(M.ikt(cl_u)), cl_u, atol=1e-12)


def test_a_zero_keeps_previous_c():
    """At A = 0 (u along workpiece z) C keeps its previous value (ARCHITECTURE.md)."""
    cl_u = np.array([[0, 0, 0, *axis(-10.0, 40.0)], [1, 0, 0, 0, 0, 1.0], [2, 0, 0, 0, 0, 1.0]])
    q = kinematics.ikt(M, cl_u)
    assert q[1, 3] == 0.0 and q[2, 3] == 0.0
    assert q[1, 4] == pytest.approx(q[0, 4]) and q[2, 4] == pytest.approx(q[0, 4])
    q = kinematics.ikt(M, np.array([[0, 0, 0, 0, 0, 1.0]]))
    assert q[0, 4] == 0.0  # first sample: C = 0
    q = kinematics.ikt(M, np.array([[0, 0, 0, 0, 0, 1.0]]), previous=[0, 0, 0, 5.0, 123.0])
    assert q[0, 4] == 123.0  # or the given previous pose


def test_c_unwraps_across_180():
    """C is continuous (no 360° jumps) across ±180° (ARCHITECTURE.md: IKT unwraps C)."""
    cs = np.linspace(150.0, 900.0, 500)
    cl_u = np.array([[0, 0, 0, *axis(-25.0, c)] for c in cs])
    q = kinematics.ikt(M, cl_u, previous=[0, 0, 0, -25.0, 150.0])
    assert np.max(np.abs(np.diff(q[:, 4]))) < 2.0
    np.testing.assert_allclose(q[:, 4], cs, atol=1e-9)
    np.testing.assert_allclose(q[:, 3], -25.0, atol=1e-9)


def test_branch_inside_a_range():
    """A = +40° is outside a_range [-120, 30]: the A = -40°, C + 180° branch is used."""
    q = kinematics.ikt(M, np.array([[0, 0, 0, *axis(40.0, 0.0)]]))
    assert q[0, 3] == pytest.approx(-40.0)
    assert abs(q[0, 4]) == pytest.approx(180.0)


def test_unreachable_pose_names_the_sample():
    cl_u = np.array([[0, 0, 0, 0, 0, 1.0]] * 4 + [[0, 0, 0, *axis(150.0, 0.0)]])
    with pytest.raises(ValueError, match="sample 4"):
        kinematics.ikt(M, cl_u)


def test_bad_input():
    with pytest.raises(ValueError, match=r"shape \(N, 6\)"):
        kinematics.ikt(M, np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"shape \(N, 5\)"):
        kinematics.fkt(M, np.zeros((3, 6)))
    with pytest.raises(ValueError, match="sample 1"):
        kinematics.ikt(M, np.array([[0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0.5, 0.5]]))
    with pytest.raises(ValueError, match="sample 2"):
        kinematics.ikt(M, np.array([[0, 0, 0, 0, 0, 1.0]] * 2 + [[np.nan, 0, 0, 0, 0, 1.0]]))
    # CAM rounding of u (7 decimals) is accepted and normalised
    q = kinematics.ikt(M, np.array([[0, 0, 0, 0.0, 0.0871557, 0.9961947]]))
    assert q[0, 3] == pytest.approx(5.0, abs=1e-4)
