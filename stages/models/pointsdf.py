"""PointSDF: the learned signed distance ``SDF^(cloud, q)`` of the paper (§IV-D).

The network of Van der Merwe et al. (ICRA 2020) encodes a partial-view cloud of 1000 points into
one global feature and decodes, for each query point, the signed distance of the full object,
squashed to (-1, 1) by a tanh output. Inputs and outputs live in the normalised frame of
:mod:`stages.models.sdf_labels` (``p_norm = (p_world - centre) * scale``, label
``tanh(SDF_TANH_GAIN * d_norm)``).

Encoder choice. The original uses four PointConv set-abstraction layers (farthest point sampling
and 32-neighbour weight nets at each of 512, 256, 64 and 36 centres). On a CPU, the neighbour
search and per-neighbour weight MLPs cost far more than the whole decoder and dominate training
time, while the planner only needs one feature per view (it is cached). We use a plain PointNet
instead: a shared per-point MLP (3 -> 64 -> 128 -> 256, ReLU) and a max-pool, then a linear
layer to the feature. It is permutation invariant, needs no neighbour search, costs three small
matrix products per point and encodes a 1000-point cloud in about 3 ms on one CPU thread.
What it gives up is PointConv's local-geometry features, which matter for fine detail on thin
parts; the decoder, which dominates query time, is unchanged in kind.

Decoder. As in PointSDF: the query is embedded by a small MLP, concatenated with the cloud
feature, passed through a ReLU MLP whose input is fed again half-way (skip connection), and a
single tanh unit.

Sizes for a CPU: four decoder layers of 128 and a 64-wide query embedding (about 70k
multiply-adds per query, once the cloud feature is folded in) where the first shipped network
had 256 and 128 (about 280k): about 4x the points per second (gradients included, one thread;
``make bench``) at the same accuracy on the real YCB scans (measured:
docs/experiments/2026-12-24-speed.md).

:class:`PointSDFField` wraps a trained model and one observed cloud as a
:class:`~stages.geometry.sdf.SignedDistance` in the world frame (metres), which is what the
contact planner and the controller's ``-grad SDF^`` step consume.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from stages.errors import InputError
from stages.geometry.sdf import DistanceQuery, as_query_points
from stages.models.sdf_labels import (
    CLOUD_POINTS,
    SDF_TANH_GAIN,
    UNIFORM_HALF_EXTENT,
    normalise_cloud,
)

log = logging.getLogger(__name__)

TANH_CLAMP = 1.0 - 1e-6
"""Outputs are clamped to ``[-TANH_CLAMP, TANH_CLAMP]`` before ``atanh`` (|d_norm| <= 7.25)."""
Z_CLAMP = float(np.arctanh(TANH_CLAMP))
"""The same clamp on the tanh unit's input ``z`` (``y = tanh(z)``)."""


@dataclass(frozen=True)
class PointSDFConfig:
    """Sizes of :class:`PointSDF`.

    Attributes:
        feature_dim: width F of the global cloud feature.
        encoder_widths: widths of the shared per-point MLP of the PointNet encoder.
        query_embed_dim: width of the query-point embedding.
        decoder_width: width of every hidden layer of the SDF decoder.
        decoder_layers: hidden layers of the decoder; the input is fed again after half of them.
        tanh_gain: the labels' ``tanh`` gain (per normalised unit), needed to convert back.
    """

    feature_dim: int = 256
    encoder_widths: tuple[int, ...] = (64, 128, 256)
    query_embed_dim: int = 64
    decoder_width: int = 128
    decoder_layers: int = 4
    tanh_gain: float = SDF_TANH_GAIN

    def to_dict(self) -> dict:
        """Plain dict for a checkpoint (``PointSDFConfig(**d)`` restores it)."""
        d = asdict(self)
        d["encoder_widths"] = list(self.encoder_widths)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PointSDFConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["encoder_widths"] = tuple(d["encoder_widths"])
        return cls(**d)


def _mlp(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for w_in, w_out in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Linear(w_in, w_out), nn.ReLU()]
    return nn.Sequential(*layers)


class PointSDF(nn.Module):
    """Partial-view cloud + query points -> tanh-scaled signed distance, normalised frame.

    Args:
        config: network sizes; defaults give a 256-d feature and a 128-wide decoder.
    """

    def __init__(self, config: PointSDFConfig | None = None):
        super().__init__()
        self.config = config or PointSDFConfig()
        c = self.config
        if c.decoder_layers < 2:
            raise InputError("PointSDF needs at least 2 decoder layers")
        self.point_mlp = _mlp([3, *c.encoder_widths])
        self.feature_head = nn.Sequential(nn.Linear(c.encoder_widths[-1], c.feature_dim), nn.ReLU())
        self.query_embed = _mlp([3, c.query_embed_dim, c.query_embed_dim])
        joint = c.feature_dim + c.query_embed_dim
        first = c.decoder_layers // 2
        self.decoder_a = _mlp([joint] + [c.decoder_width] * first)
        self.decoder_b = _mlp(
            [c.decoder_width + joint] + [c.decoder_width] * (c.decoder_layers - first)
        )
        self.out = nn.Linear(c.decoder_width, 1)

    def encode(self, clouds: torch.Tensor) -> torch.Tensor:
        """Clouds (B, P, 3) normalised (P = 1000 for PointSDF) -> features (B, F)."""
        if clouds.ndim != 3 or clouds.shape[-1] != 3:
            raise InputError(f"clouds must have shape (B, P, 3), got {tuple(clouds.shape)}")
        per_point = self.point_mlp(clouds)
        return self.feature_head(per_point.max(dim=1).values)

    def decode(self, features: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """Features (B, F) and queries (B, Q, 3) normalised -> outputs (B, Q) in (-1, 1)."""
        if queries.ndim != 3 or queries.shape[-1] != 3 or features.shape[0] != queries.shape[0]:
            raise InputError(
                f"decode needs features (B, F) and queries (B, Q, 3), got "
                f"{tuple(features.shape)} and {tuple(queries.shape)}"
            )
        expanded = features[:, None, :].expand(-1, queries.shape[1], -1)
        joint = torch.cat([expanded, self.query_embed(queries)], dim=-1)
        hidden = self.decoder_b(torch.cat([self.decoder_a(joint), joint], dim=-1))
        return torch.tanh(self.out(hidden)).squeeze(-1)

    def forward(self, clouds: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
        """Clouds (B, P, 3) and queries (B, Q, 3), normalised -> outputs (B, Q) in (-1, 1)."""
        return self.decode(self.encode(clouds), queries)


def label_box_projection(q_norm: np.ndarray) -> np.ndarray:
    """The closest points (N, 3) of the label box ``[-UNIFORM_HALF_EXTENT,
    UNIFORM_HALF_EXTENT]^3`` to normalised queries ``q_norm`` (N, 3): the queries themselves
    inside it. The network is decoded there (see :func:`_beyond_label_box`)."""
    return np.clip(q_norm, -UNIFORM_HALF_EXTENT, UNIFORM_HALF_EXTENT)


def _beyond_label_box(
    q_norm: np.ndarray, d_at_y: np.ndarray, g_at_y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N,) and gradients (N, 3) at normalised queries ``q_norm`` (N, 3) from the
    network's answers ``d_at_y`` (N,), ``g_at_y`` (N, 3) at their projections
    y = :func:`label_box_projection` (normalised units in and out; gradients are scale-free).
    Inside the label box ``B`` (y = x) those answers are returned as they are; every query
    outside it is answered from the box's surface instead of the network's extrapolation.

    For x outside B, y is the closest point of B. The object lies in B, and projecting onto a
    convex set gives, for every surface point s in B, ``|x - s|^2 >= |x - y|^2 + |y - s|^2``;
    so the object's SDF at x is at least ``sqrt(|x - y|^2 + max(SDF(y), 0)^2)``, with SDF(y)
    the network's answer at y (on the box's surface, where it was trained). That value is
    returned: a lower bound of the true distance, equal to the network's at the box's faces
    (continuous), and rising outward (no phantom minimum beside the box, where the network's
    extrapolation used to dip and stall Eq. 5). Its gradient is
    ``((x - y) + max(SDF(y), 0) P grad SDF(y)) / value``, with P keeping the axes along which x
    is inside the box's range (dy/dx)."""
    d_norm = np.asarray(d_at_y, dtype=float)
    gradients = np.asarray(g_at_y, dtype=float)
    excess = np.abs(q_norm) - UNIFORM_HALF_EXTENT
    rows = np.flatnonzero(np.any(excess > 0.0, axis=1))
    if not len(rows):
        return d_norm, gradients
    d_norm, gradients = d_norm.copy(), gradients.copy()
    x = q_norm[rows]
    beyond = x - label_box_projection(x)  # x - y
    on_face = np.maximum(d_norm[rows], 0.0)
    free_axes = (excess[rows] <= 0.0).astype(float)  # dy/dx: 1 where x is within the range
    value = np.sqrt(np.sum(beyond**2, axis=1) + on_face**2)
    gradients[rows] = (beyond + on_face[:, None] * free_axes * gradients[rows]) / value[:, None]
    d_norm[rows] = value
    return d_norm, gradients


class PointSDFField:
    """A trained :class:`PointSDF` and one observed cloud as a world-frame ``SignedDistance``.

    The cloud is normalised once (:func:`~stages.models.sdf_labels.normalise_cloud`) and its
    feature cached. :meth:`query` maps world points into the normalised frame, decodes, undoes
    the tanh (``atanh`` of the output clamped to ``TANH_CLAMP``, divided by the gain) and the
    scale (``d_metres = d_norm / scale``). Gradients are d(d_metres)/d(p_world) by autograd
    through the whole chain, so they are exact derivatives of the returned values; because the
    map is an isotropic scaling, they equal the normalised-frame gradients. The network is only
    trained inside the label box ``[-0.6, 0.6]^3`` normalised units (every training query and
    the object lie in it: the recipe's uniform block covers the hidden back), and outside it
    the extrapolated values can cross zero: on a 3.3 cm tuna can Eq. 5 put three fingertips on
    such a phantom surface 5-7 cm beside and above the can (normalised y -1.1, z 0.7), and where
    they do not, they dip beside the box (7 cm from a tuna can's axis: 13 mm where the truth is
    27 mm), a local minimum of SDF^ on which Eq. 5 stalls. Outside the box every distance is
    therefore answered from the box's surface (:func:`_beyond_label_box`): a true lower bound
    of the object's SDF, continuous with the network's at the box's faces and rising outward.

    Attributes:
        cloud: (1000, 3) the normalised input cloud the cached ``feature`` (1, F) was encoded from.
        frame: the view's :class:`~stages.models.sdf_labels.CloudFrame` (centre m, scale 1/m).

    Args:
        model: a trained model; used in eval mode, in its own dtype and device.
        cloud_world: (N, 3) world, m; the partial-view cloud (resampled to 1000 when N != 1000).
        seed: seeds the resampling so one cloud always gives one field.
        chunk: queries decoded per block (bounds memory; 1,024 keeps a block's activations in
            cache: 1.5x the points per second of 16,384 on one core).
    """

    def __init__(self, model: PointSDF, cloud_world: np.ndarray, seed: int = 0, chunk: int = 1024):
        if not isinstance(model, PointSDF):
            raise InputError(f"PointSDFField needs a PointSDF model, got {type(model).__name__}")
        if chunk < 1:
            raise InputError(f"chunk must be positive, got {chunk}")
        self.cloud, self.frame = normalise_cloud(cloud_world, np.random.default_rng(seed))
        self.model = model.eval()
        self.chunk = chunk
        param = next(model.parameters())
        self._dtype, self._device = param.dtype, param.device
        self._gain = float(model.config.tanh_gain)
        with torch.no_grad():
            cloud = torch.as_tensor(self.cloud, dtype=self._dtype, device=self._device)
            self.feature = model.encode(cloud[None])
        log.debug(
            "PointSDFField: %d cloud points, centre %s m, scale %.2f per m",
            CLOUD_POINTS,
            np.round(self.frame.centre, 4),
            self.frame.scale,
        )

    def query(self, points: np.ndarray) -> DistanceQuery:
        """Signed distances (N,) m and gradients (N, 3) world at ``points`` (N, 3) world, m.

        Decoded by :class:`_CloudDecoder` (this cloud's feature folded into the decoder's
        biases, input gradients by a hand-written backward pass, in NumPy);
        :meth:`query_autograd` gives the same values through autograd."""
        points = as_query_points(points)
        values = np.empty(len(points))
        gradients = np.empty((len(points), 3))
        decoder = self._decoder
        centre = self.frame.centre.astype(decoder.dtype)
        scale = decoder.dtype.type(self.frame.scale)
        for start in range(0, len(points), self.chunk):
            stop = start + self.chunk
            q = (points[start:stop].astype(decoder.dtype) - centre) * scale
            d_norm, grad = self._decode_normalised(label_box_projection(q))
            d_norm, grad = _beyond_label_box(q.astype(float), d_norm, grad)
            values[start:stop] = d_norm / self.frame.scale
            gradients[start:stop] = grad
        return DistanceQuery(values, gradients)

    def _decode_normalised(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The network's distances (M,) and gradients (M, 3) at normalised points ``q`` (M, 3)
        (normalised units; the decoder's dtype), by :class:`_CloudDecoder`."""
        z, dz_dq = self._decoder.forward_backward(q)
        # atanh(clamp(tanh(z))) is z clipped at atanh(TANH_CLAMP): taken directly, without
        # float32 tanh's rounding near +-1 (which atanh amplifies by 1 / (1 - y^2))
        inside = np.abs(z) < Z_CLAMP  # the clamp passes no gradient, as in autograd
        d_norm = np.clip(z, -Z_CLAMP, Z_CLAMP) / self._gain
        # d(d_m)/dp = d(d_norm)/dz * dz/dq * scale / scale
        grad = np.where(inside[:, None], dz_dq / self._gain, 0.0)
        return d_norm.astype(float), grad.astype(float)

    def query_autograd(self, points: np.ndarray) -> DistanceQuery:
        """:meth:`query` by autograd through :meth:`PointSDF.decode` (the reference the fast
        path is tested and benchmarked against)."""
        points = as_query_points(points)
        values = np.empty(len(points))
        gradients = np.empty((len(points), 3))
        for start in range(0, len(points), self.chunk):
            stop = start + self.chunk
            q = (points[start:stop] - self.frame.centre) * self.frame.scale
            d_norm, g = _beyond_label_box(q, *self._autograd_normalised(label_box_projection(q)))
            values[start:stop] = d_norm / self.frame.scale
            gradients[start:stop] = g
        return DistanceQuery(values, gradients)

    def _autograd_normalised(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_decode_normalised` by autograd through :meth:`PointSDF.decode`."""
        q_t = torch.as_tensor(q, dtype=self._dtype, device=self._device).requires_grad_(True)
        y = self.model.decode(self.feature, q_t[None])[0]
        d = torch.atanh(y.clamp(-TANH_CLAMP, TANH_CLAMP)) / self._gain
        (grad,) = torch.autograd.grad(d.sum(), q_t)
        return d.detach().cpu().numpy().astype(float), grad.cpu().numpy().astype(float)

    @functools.cached_property
    def _decoder(self) -> _CloudDecoder:
        return _CloudDecoder(self.model, self.feature[0])


class _CloudDecoder:
    """:meth:`PointSDF.decode` for one cloud, with its input gradient, without autograd.

    The cloud feature enters the decoder only through the first layer of each half (it is
    concatenated with the query embedding, and again at the skip connection), so its share
    ``W_feature @ feature`` is folded into those layers' biases once; a query then costs the
    embedding and the two halves' remaining columns. The gradient dy/dq (Q, 3) comes from one
    hand-written backward pass through the ReLU masks: the transposed weights only, as
    autograd would do for an input gradient, without its bookkeeping. The weights are NumPy
    arrays in the model's dtype (float32 as trained): on the planner's blocks of tens of
    points, torch's per-operation overhead is most of the cost (NumPy: 0.29 ms against torch's
    0.39 ms for 40 points, 4.3 against 5.9 ms for 1,024, one thread, the 128-wide decoder).
    Same values as :meth:`PointSDF.decode` up to rounding.
    """

    def __init__(self, model: PointSDF, feature: torch.Tensor):
        with torch.no_grad():
            F = model.config.feature_dim
            linears = lambda seq: [m for m in seq if isinstance(m, nn.Linear)]  # noqa: E731
            embed, half_a, half_b = (
                linears(model.query_embed),
                linears(model.decoder_a),
                linears(model.decoder_b),
            )
            layers = [(m.weight, m.bias) for m in embed]
            first = half_a[0]  # input [feature (F), embedding (E)]
            layers.append((first.weight[:, F:], first.bias + first.weight[:, :F] @ feature))
            layers += [(m.weight, m.bias) for m in half_a[1:]]
            skip = half_b[0]  # input [hidden (H), feature (F), embedding (E)]
            H = half_a[-1].out_features
            w = skip.weight
            layers.append(
                (
                    torch.cat([w[:, :H], w[:, H + F :]], dim=1),
                    skip.bias + w[:, H : H + F] @ feature,
                )
            )
            layers += [(m.weight, m.bias) for m in half_b[1:]]

            def array(t: torch.Tensor) -> np.ndarray:
                return np.ascontiguousarray(t.detach().cpu().numpy())

            self.dtype = array(model.out.weight).dtype

            # (W^T for x @ W^T, W for the backward pass, bias)
            self.layers = [(array(wt.T), array(wt), array(b)) for wt, b in layers]
            self.n_embed, self.n_a = len(embed), len(half_a)
            self.hidden = H
            self.out_w = array(model.out.weight[0])
            self.out_b = array(model.out.bias)

    def forward_backward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised queries (Q, 3) -> the tanh unit's input ``z`` (Q,) (the output is
        ``tanh(z)``) and dz/dq (Q, 3), in the model's dtype."""
        masks, x = [], np.asarray(q, dtype=self.dtype)
        embedding = None
        for k, (wt, _, b) in enumerate(self.layers):
            if k == self.n_embed + self.n_a:  # the skip connection
                x = np.concatenate([x, embedding], axis=1)
            x = x @ wt
            x += b
            np.maximum(x, 0.0, out=x)
            masks.append(x > 0)
            if k == self.n_embed - 1:
                embedding = x
        z = x @ self.out_w + self.out_b
        g = np.broadcast_to(self.out_w, x.shape)  # dz/d(last hidden)
        g_embedding = None
        for k in range(len(self.layers) - 1, -1, -1):
            g = (g * masks[k]) @ self.layers[k][1]  # dy/d(this layer's input)
            if k == self.n_embed + self.n_a:  # split the skip input: [hidden, embedding]
                g, g_embedding = g[:, : self.hidden], g[:, self.hidden :]
            if k == self.n_embed:  # the first decoder layer's input is the embedding
                g = g + g_embedding
        return z, g


def load_pointsdf(path) -> PointSDF:
    """The trained :class:`PointSDF` of a complete ``pointsdf.pt`` (``vtgrasp train-sdf``).

    Returns the model in eval mode, float32, on the CPU. Raises :class:`InputError` (one line
    naming the file) when the file is missing, not a checkpoint, of another kind, unfinished,
    or its weights do not fit its recorded network sizes.
    """
    from stages.io.checkpoint import load_checkpoint, require_complete

    record = load_checkpoint(path, "pointsdf")
    require_complete(record, path)
    try:
        config = PointSDFConfig.from_dict(record["model_config"]["pointsdf"])
        model = PointSDF(config)
        model.load_state_dict(record["models"]["pointsdf"])
    except (KeyError, TypeError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"{path}: not a usable PointSDF checkpoint ({first})") from None
    return model.eval()
