"""spaformer: sequential 3D part assembly with transformers.

``import spaformer`` is light (no torch): the functions below import what they need when called.
"""

__version__ = "0.1.0"


def load(checkpoint=None, n_points=None, device="cpu"):
    """Load a checkpoint to assemble parts: ``spaformer.load(ckpt).assemble(parts, order)``.

    ``checkpoint`` is a checkpoint or run directory, or the name of shipped weights (see
    :func:`list_pretrained`); None: the default shipped weights (``general``). See
    :class:`spaformer.engine.assemble.Assembler`.
    """
    from spaformer.engine.assemble import load as _load
    from spaformer.engine.weights import DEFAULT_WEIGHTS

    return _load(DEFAULT_WEIGHTS if checkpoint is None else checkpoint, n_points=n_points, device=device)


def list_pretrained():
    """The shipped weights' model cards (:class:`spaformer.engine.weights.ModelCard`), sorted by name.

    Each card's ``name`` can be given to :func:`load`; ``card.summary()`` is what ``spaformer weights``
    prints (model, training data, updates, metrics).
    """
    from spaformer.engine.weights import list_pretrained as _list

    return _list()
