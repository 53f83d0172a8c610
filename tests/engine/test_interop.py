"""LAMMPS data files and extended XYZ round-trip."""

import io

import numpy as np

from chainshear.engine.interop import read_extxyz, read_lammps_data, write_extxyz, write_lammps_data


def test_lammps_data_round_trip(chain_packing, tmp_path):
    path = tmp_path / "packing.data"
    write_lammps_data(path, chain_packing)
    text = path.read_text()
    assert "atoms" in text and "Bonds" in text and "xy xz yz" in text
    back = read_lammps_data(path)
    assert np.array_equal(back.pos, chain_packing.pos)
    assert np.array_equal(back.rad, chain_packing.rad)
    assert back.box == chain_packing.box
    assert np.array_equal(back.chain_start, chain_packing.chain_start)
    b1, b2 = back.bonds(), chain_packing.bonds()
    assert all(np.array_equal(x, y) for x, y in zip(b1, b2))


def test_extxyz_frames(chain_packing):
    buf = io.StringIO()
    chain = np.full(chain_packing.n, -1)
    chain[:32] = 0
    for off in (0.0, 3.5):
        write_extxyz(buf, chain_packing.pos, chain_packing.rad, chain_packing.box, offset=off, chain=chain,
                     info={"strain": off})
    buf.seek(0)
    frames = read_extxyz(buf)
    assert len(frames) == 2
    assert np.allclose(frames[1]["pos"], chain_packing.pos)
    assert 'Lattice="' in frames[1]["header"] and "3.5" in frames[1]["header"]
