import shutil

import pytest
import torch

from lego_drive.text import MINILM_SHA256, MiniLMEncoder, TextEncoderError, minilm_dir, verify_minilm


def test_minilm_embeds_normalised_cached_and_tells_commands_apart(minilm):
    texts = ["Switch to the left lane", "Stop at the bus stop", "Switch to the left lane"]
    e = minilm.encode(texts)
    assert e.shape == (3, 384) and e.dtype == torch.float32
    assert torch.allclose(e.norm(dim=1), torch.ones(3), atol=1e-5)
    assert torch.equal(e[0], e[2]) and len(minilm.cache) >= 2
    assert float(e[0] @ e[1]) < 0.9
    assert minilm.encode([]).shape == (0, 384)


def test_shipped_files_have_the_upstream_hashes():
    verify_minilm(minilm_dir())  # raises otherwise
    assert set(MINILM_SHA256) == {"model.safetensors", "tokenizer.json"}


@pytest.mark.parametrize("name", ["tokenizer.json", "model.safetensors"])
def test_a_tampered_file_is_refused(tmp_path, name):
    copy = tmp_path / "minilm"
    shutil.copytree(minilm_dir(), copy)
    with open(copy / name, "r+b") as fh:
        fh.seek(100)
        b = fh.read(1)
        fh.seek(100)
        fh.write(bytes([b[0] ^ 0xFF]))
    with pytest.raises(TextEncoderError, match="refusing"):
        MiniLMEncoder(copy)


def test_a_missing_file_is_refused(tmp_path):
    copy = tmp_path / "minilm"
    shutil.copytree(minilm_dir(), copy)
    (copy / "tokenizer.json").unlink()
    with pytest.raises(TextEncoderError, match="missing"):
        MiniLMEncoder(copy)
