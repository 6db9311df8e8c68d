"""Backbones: the packaged efficientnet-lite0 weights are really in use; DINOv3 from a local dir."""

import os

import cv2
import numpy as np
import pytest
import torch

from mimic_core.model import PRESETS, ViTConfig
from mimic_core.model.backbones import (
    EFFICIENTNET_STRIDE16_BLOCKS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    BackboneError,
    DINOv3,
    EfficientNetLite0,
    RandomWeightsWarning,
    SmallCNN,
    build_backbone,
    build_efficientnet,
    efficientnet_weights_path,
    load_efficientnet_state,
)

DAISY, PALACE, MONASTERY, BELL_COTE, CHURCH, STUPA = 985, 698, 663, 442, 497, 832


def sample_photo(name: str, size: int = 224) -> torch.Tensor:
    """scikit-learn's bundled sample photo, centre-cropped and resized: (1, 3, size, size) uint8."""
    import sklearn

    path = os.path.join(os.path.dirname(sklearn.__file__), "datasets", "images", name)
    im = cv2.imread(path)[:, :, ::-1]
    h, w = im.shape[:2]
    s = min(h, w)
    im = im[(h - s) // 2 : (h - s) // 2 + s, (w - s) // 2 : (w - s) // 2 + s]
    im = cv2.resize(np.ascontiguousarray(im), (size, size), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(im).permute(2, 0, 1).unsqueeze(0).contiguous()


@pytest.fixture(scope="module")
def lite0():
    return EfficientNetLite0(224, pretrained=True).eval()


def classify(backbone, images):
    """Our backbone's global embedding through the packaged ImageNet classifier -> probabilities."""
    state = load_efficientnet_state()
    with torch.no_grad():
        glob, _ = backbone(images)
        return torch.softmax(glob @ state["_fc.weight"].T + state["_fc.bias"], dim=-1)


def test_packaged_weights_fit_exactly():
    state = load_efficientnet_state()
    net = build_efficientnet(224)
    assert set(state) == set(net.state_dict())  # zero missing, zero unexpected
    result = net.load_state_dict(state, strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    assert efficientnet_weights_path().suffix == ".pth"


def test_outputs_equal_the_companion_package_model(lite0):
    """Same numbers as the package's own from_pretrained loader, to 1e-5."""
    from efficientnet_lite_pytorch import EfficientNet

    ref = EfficientNet.from_pretrained("efficientnet-lite0", weights_path=str(efficientnet_weights_path())).eval()
    images = torch.cat([sample_photo("china.jpg"), sample_photo("flower.jpg")])
    x = lite0.normalize(images)  # (x - 127) / 128, computed as ours does so rounding is the same
    assert torch.allclose(x, (images.float() - 127.0) / 128.0, atol=1e-6)
    taps = {}
    ref._blocks[EFFICIENTNET_STRIDE16_BLOCKS - 1].register_forward_hook(lambda m, i, o: taps.setdefault("p", o))
    with torch.no_grad():
        ref_feat = ref.extract_features(x)
        ref_logits = ref(x)
        glob, patches = lite0(images)
    assert torch.allclose(glob, ref_feat.mean(dim=(2, 3)), atol=1e-5)
    assert torch.allclose(patches, taps["p"], atol=1e-5)
    assert patches.shape == (2, 112, 14, 14) and glob.shape == (2, 1280)
    state = load_efficientnet_state()
    assert torch.allclose(glob @ state["_fc.weight"].T + state["_fc.bias"], ref_logits, atol=1e-4)


def test_imagenet_classes_make_sense(lite0):
    probs = classify(lite0, torch.cat([sample_photo("flower.jpg"), sample_photo("china.jpg")]))
    assert probs[0].argmax().item() == DAISY
    top5 = set(probs[1].topk(5).indices.tolist())
    assert top5 & {PALACE, MONASTERY, BELL_COTE, CHURCH, STUPA}
    # random weights know nothing of daisies
    torch.manual_seed(0)
    with pytest.warns(RandomWeightsWarning):
        rand = build_backbone(PRESETS["cpu-small"].replace(pretrained=False, image_size=224)).eval()
    assert classify(rand, sample_photo("flower.jpg"))[0].argmax().item() != DAISY


def test_tf_normalisation_is_the_right_one(lite0):
    """(x - 127) / 128 (TF EfficientNet-Lite) beats ImageNet mean/std on the daisy."""
    flower = sample_photo("flower.jpg")
    ours = classify(lite0, flower)[0, DAISY]
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    lite0.normalize.mean.copy_(mean)
    lite0.normalize.std.copy_(std)
    try:
        imagenet = classify(lite0, flower)[0, DAISY]
    finally:
        lite0.normalize.mean.fill_(127.0 / 255.0)
        lite0.normalize.std.fill_(128.0 / 255.0)
    assert ours > 1.5 * imagenet


def test_cpu_small_grid_is_8x8():
    bb = EfficientNetLite0(128, pretrained=True).eval()
    with torch.no_grad():
        glob, patches = bb(torch.zeros(2, 3, 128, 128, dtype=torch.uint8))
    assert glob.shape == (2, 1280) and patches.shape == (2, 112, 8, 8)


def test_small_cnn_interface():
    bb = SmallCNN((8, 16, 32))
    glob, patches = bb(torch.randint(0, 256, (2, 3, 64, 64), dtype=torch.uint8))
    assert glob.shape == (2, 32) and patches.shape == (2, 32, 8, 8)


TINY_VIT = ViTConfig(
    hidden_size=32, num_layers=2, num_heads=2, intermediate_size=64, patch_size=8, num_register_tokens=4
)


def test_dinov3_random_init_warns_and_has_the_grid():
    config = PRESETS["tiny"].replace(backbone="dinov3", vit=TINY_VIT)
    with pytest.warns(RandomWeightsWarning, match="randomly initialised"):
        bb = build_backbone(config).eval()
    images = torch.randint(0, 256, (2, 3, 64, 64), dtype=torch.uint8)
    with torch.no_grad():
        glob, patches = bb(images)
        again, _ = bb(images)
    assert glob.shape == (2, 32) and patches.shape == (2, 32, 8, 8)
    assert torch.equal(glob, again)  # eval mode: RoPE coordinates are not jittered


def test_dinov3_loads_a_local_directory(tmp_path):
    from transformers import DINOv3ViTModel

    from mimic_core.model.backbones import dinov3_hf_config

    torch.manual_seed(1)
    ref = DINOv3ViTModel(dinov3_hf_config(TINY_VIT, 64)).eval()
    ref.save_pretrained(tmp_path / "dino")
    vit = ViTConfig(**{**TINY_VIT.__dict__, "weights_dir": str(tmp_path / "dino")})
    config = PRESETS["tiny"].replace(backbone="dinov3", vit=vit, pretrained=True)
    bb = build_backbone(config).eval()
    ref_state = ref.state_dict()
    assert all(torch.equal(v, ref_state[k]) for k, v in bb.vit.state_dict().items())
    images = torch.randint(0, 256, (1, 3, 64, 64), dtype=torch.uint8)
    x = (images.float() / 255 - torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)) / torch.tensor(IMAGENET_STD).view(
        1, 3, 1, 1
    )
    with torch.no_grad():
        glob, _ = bb(images)
        assert torch.allclose(glob, ref(pixel_values=x).pooler_output, atol=1e-6)
    wrong = ViTConfig(**{**vit.__dict__, "num_layers": 3})
    with pytest.raises(BackboneError, match="num_hidden_layers=2"):
        DINOv3(wrong, 64, pretrained=True)
    with pytest.raises(BackboneError, match="no config.json"):
        DINOv3(ViTConfig(**{**vit.__dict__, "weights_dir": str(tmp_path)}), 64, pretrained=True)
