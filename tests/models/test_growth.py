import pytest
import torch

from spaformer.models.growth import IDENTITY_ZEROED, deepened_state, encoder_layer_count
from spaformer.models.spaformer import SPAFormer
from testkit.models import tiny_spaformer, trained_spaformer


def tiny(num_layers: int, **kw) -> SPAFormer:
    return tiny_spaformer(num_layers=num_layers, **kw)


def trained(num_layers: int, seed: int = 1, **kw) -> SPAFormer:
    return trained_spaformer(seed, num_layers=num_layers, **kw)


def test_a_deepened_model_predicts_exactly_what_the_trained_one_did(make_batch):
    small = trained(1)
    torch.manual_seed(7)
    deep = tiny(3)
    state, grown = deepened_state(small.state_dict(), deep)
    deep.load_state_dict(state)
    assert grown == {"encoder": (1, 3)}
    batch = make_batch([3, 5, 2])
    with torch.no_grad():
        assert torch.equal(deep(batch), small(batch))  # x + 0 + 0 is x, bit for bit


def test_new_layers_keep_their_fresh_weights_except_the_zeroed_projections():
    torch.manual_seed(7)
    deep = tiny(3)
    fresh = {k: v.clone() for k, v in deep.state_dict().items()}
    state, _ = deepened_state(trained(1).state_dict(), deep)
    for i in (1, 2):
        prefix = f"encoder.layers.{i}."
        for name in IDENTITY_ZEROED:
            assert not state[prefix + name].any()
        assert torch.equal(state[prefix + "attn.qkv.weight"], fresh[prefix + "attn.qkv.weight"])
        assert state[prefix + "attn.qkv.weight"].abs().sum() > 0
    assert encoder_layer_count(state, "encoder") == 3


def test_the_zeroed_projections_learn_from_the_first_update(make_batch):
    deep = tiny(2).train()
    state, _ = deepened_state(trained(1).state_dict(), deep)
    deep.load_state_dict(state)
    deep(make_batch([3, 4])).square().sum().backward()
    layer = deep.encoder.layers[1]
    assert layer.attn.out.weight.grad.abs().sum() > 0
    assert layer.ffn[3].weight.grad.abs().sum() > 0


def test_what_cannot_be_grown_is_refused():
    with pytest.raises(ValueError, match="tensors this model lacks: encoder.layers.2"):
        deepened_state(trained(3).state_dict(), tiny(2))  # fewer layers than the weights
    wider = tiny(2, ffn_dim=128)
    with pytest.raises(ValueError, match=r"encoder.layers.0.ffn.0.weight: shape \(64, 32\) in the trained"):
        deepened_state(trained(1).state_dict(), wider)
    with pytest.raises(ValueError, match="only pre-norm encoders can grow"):
        deepened_state(trained(1, norm_first=False).state_dict(), tiny(2, norm_first=False))
    partial = {k: v for k, v in trained(1).state_dict().items() if not k.startswith("head.")}
    with pytest.raises(ValueError, match="lack tensors that no new encoder layer explains"):
        deepened_state(partial, tiny(2))
