"""Spectra of a uniformly sampled record: amplitude spectrum, Welch PSD, interpolated peaks, harmonics.

Conventions
-----------
- Single-sided spectra, frequencies from 0 to the Nyquist frequency.
- :func:`amplitude_spectrum` is scaled so that a sinusoid of amplitude ``A`` (in the record's units) shows a
  peak of height ``A`` (Hann window, coherent gain corrected): this is the "FFT of the tip deflection" of the
  paper's Figs. 13 and 15, in plate thicknesses when the record is.
- :func:`welch_psd` is a power spectral density, units^2/Hz, whose integral over frequency is the variance.
- Every spectrum states its resolution: the bin spacing ``bin_hz`` and the window's equivalent noise bandwidth
  ``enbw_hz`` (the width a pure tone is smeared over; for Hann 1.5 / T of the analysed segment).
- Peak frequencies are refined between bins by fitting a parabola to the log magnitude at the three bins around
  the maximum of a zero-padded Hann spectrum ("Gaussian" interpolation). With zero padding by 8 the bias is far
  below 1e-3 of a bin; the error is then set by noise and by the record length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft

from analysis.inputs.recording import AnalysisInputError

__all__ = [
    "Spectrum",
    "SpectralPeak",
    "amplitude_spectrum",
    "welch_psd",
    "dominant_peak",
    "peak_near",
    "harmonic_ratios",
    "band_power",
    "band_analytic_signal",
    "band_gain",
    "check_record",
]


@dataclass(frozen=True)
class Spectrum:
    """A single-sided spectrum.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (k,)
    values : ndarray, shape (k,)
        Amplitude (record units) or PSD (record units^2/Hz), see ``kind``.
    kind : str
        ``"amplitude"`` or ``"psd"``.
    bin_hz : float
        Spacing of the frequency bins, Hz.
    enbw_hz : float
        Equivalent noise bandwidth of the window over the analysed segment, Hz (the resolution).
    segment_s : float
        Length of the segment each FFT was taken over, s.
    n_averages : int
        Number of averaged segments (1 for a single FFT).
    """

    frequencies_hz: np.ndarray
    values: np.ndarray
    kind: str
    bin_hz: float
    enbw_hz: float
    segment_s: float
    n_averages: int


@dataclass(frozen=True)
class SpectralPeak:
    """A spectral peak refined between bins.

    Attributes
    ----------
    frequency_hz : float
        Interpolated peak frequency, Hz.
    amplitude : float
        Interpolated sinusoid amplitude at the peak (record units).
    bin_hz : float
        Bin spacing of the (zero-padded) spectrum it was found in, Hz.
    resolution_hz : float
        Frequency resolution of the record, the Hann ENBW 1.5 / T, Hz (two tones closer than about this are
        not separated).
    """

    frequency_hz: float
    amplitude: float
    bin_hz: float
    resolution_hz: float


def check_record(x: np.ndarray, sample_rate_hz: float, min_samples: int = 8) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise AnalysisInputError(f"expected a 1-D record, got shape {x.shape}")
    if x.size < min_samples:
        raise AnalysisInputError(f"record too short for a spectrum: {x.size} samples (need >= {min_samples})")
    if not np.isfinite(sample_rate_hz) or sample_rate_hz <= 0.0:
        raise AnalysisInputError(f"sample rate must be positive and finite, got {sample_rate_hz!r}")
    if not np.all(np.isfinite(x)):
        raise AnalysisInputError("record holds non-finite values")
    return x


def amplitude_spectrum(x: np.ndarray, sample_rate_hz: float, zero_pad_factor: int = 1) -> Spectrum:
    """Hann-windowed single-sided amplitude spectrum; a sinusoid of amplitude A peaks at A.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record (any units); its mean is removed.
    sample_rate_hz : float
        Sample rate, Hz.
    zero_pad_factor : int
        FFT length is ``zero_pad_factor * n`` (rounded up to a fast length): finer bins, same resolution.

    Returns
    -------
    Spectrum
        ``kind="amplitude"``, ``enbw_hz = 1.5 fs / n``.
    """
    x = check_record(x, sample_rate_hz)
    if zero_pad_factor < 1:
        raise AnalysisInputError(f"zero_pad_factor must be >= 1, got {zero_pad_factor}")
    n = x.size
    w = np.hanning(n)
    nfft = sp_fft.next_fast_len(int(zero_pad_factor) * n, real=True)
    spec = sp_fft.rfft((x - x.mean()) * w, nfft)
    amp = 2.0 * np.abs(spec) / w.sum()
    amp[0] *= 0.5
    freqs = np.arange(amp.size) * (sample_rate_hz / nfft)
    return Spectrum(freqs, amp, "amplitude", sample_rate_hz / nfft, 1.5 * sample_rate_hz / n, n / sample_rate_hz, 1)


def welch_psd(
    x: np.ndarray,
    sample_rate_hz: float,
    resolution_hz: float | None = None,
    overlap: float = 0.5,
) -> Spectrum:
    """Welch power spectral density with Hann segments, the segment length chosen from the resolution.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record (any units); each segment's mean is removed.
    sample_rate_hz : float
        Sample rate, Hz.
    resolution_hz : float, optional
        Wanted resolution (Hann ENBW 1.5 / T_segment), Hz. Default: 8 segments over the record.
    overlap : float
        Segment overlap fraction in [0, 1).

    Returns
    -------
    Spectrum
        ``kind="psd"`` (units^2/Hz), with the achieved ``enbw_hz`` and the number of averages.

    Raises
    ------
    AnalysisInputError
        If the record is shorter than one segment of the asked resolution.
    """
    x = check_record(x, sample_rate_hz)
    if not 0.0 <= overlap < 1.0:
        raise AnalysisInputError(f"overlap must be in [0, 1), got {overlap}")
    if resolution_hz is None:
        nperseg = max(8, x.size // 8)
    else:
        if resolution_hz <= 0.0:
            raise AnalysisInputError(f"resolution_hz must be positive, got {resolution_hz}")
        nperseg = int(np.ceil(1.5 * sample_rate_hz / resolution_hz))
        if nperseg > x.size:
            raise AnalysisInputError(
                f"record of {x.size / sample_rate_hz:.3g} s is too short for a resolution of {resolution_hz} Hz "
                f"(needs {nperseg / sample_rate_hz:.3g} s)"
            )
    noverlap = int(overlap * nperseg)
    from scipy import signal as sp_signal  # here: scipy.signal costs 0.7 s to import, and calibrate never needs it

    freqs, psd = sp_signal.welch(
        x, fs=sample_rate_hz, window="hann", nperseg=nperseg, noverlap=noverlap, detrend="constant",
        scaling="density", return_onesided=True,
    )
    step = nperseg - noverlap
    n_avg = 1 + (x.size - nperseg) // step
    return Spectrum(freqs, psd, "psd", sample_rate_hz / nperseg, 1.5 * sample_rate_hz / nperseg,
                    nperseg / sample_rate_hz, int(n_avg))


def _interpolate_peak(freqs: np.ndarray, amp: np.ndarray, k: int) -> tuple[float, float]:
    """Parabola through log amplitude at bins k-1, k, k+1: (frequency, amplitude)."""
    if k <= 0 or k >= amp.size - 1:
        return float(freqs[k]), float(amp[k])
    tiny = np.finfo(float).tiny
    a, b, c = np.log(np.maximum(amp[k - 1 : k + 2], tiny))
    denom = a - 2.0 * b + c
    if denom >= 0.0:
        return float(freqs[k]), float(amp[k])
    p = 0.5 * (a - c) / denom
    p = float(np.clip(p, -0.5, 0.5))
    df = freqs[1] - freqs[0]
    return float(freqs[k] + p * df), float(np.exp(b - 0.25 * (a - c) * p))


def dominant_peak(
    x: np.ndarray,
    sample_rate_hz: float,
    fmin_hz: float,
    fmax_hz: float,
    zero_pad_factor: int = 8,
) -> SpectralPeak:
    """The largest peak of the amplitude spectrum between ``fmin_hz`` and ``fmax_hz``, refined.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record.
    sample_rate_hz : float
        Sample rate, Hz.
    fmin_hz, fmax_hz : float
        Search band, Hz, ``0 <= fmin < fmax <= fs / 2``.
    zero_pad_factor : int
        Zero padding of the FFT (8: interpolation bias negligible).

    Returns
    -------
    SpectralPeak
    """
    if not 0.0 <= fmin_hz < fmax_hz <= 0.5 * sample_rate_hz + 1e-9:
        raise AnalysisInputError(
            f"peak search band [{fmin_hz}, {fmax_hz}] Hz must satisfy 0 <= fmin < fmax <= fs/2 = {0.5 * sample_rate_hz}"
        )
    spec = amplitude_spectrum(x, sample_rate_hz, zero_pad_factor)
    return peak_near(spec, 0.5 * (fmin_hz + fmax_hz), 0.5 * (fmax_hz - fmin_hz))


def peak_near(spectrum: Spectrum, frequency_hz: float, halfwidth_hz: float) -> SpectralPeak:
    """The largest peak of an amplitude spectrum within ``frequency_hz +/- halfwidth_hz``, refined.

    Parameters
    ----------
    spectrum : Spectrum
        An amplitude spectrum (:func:`amplitude_spectrum`).
    frequency_hz, halfwidth_hz : float
        Search window, Hz.

    Returns
    -------
    SpectralPeak
    """
    if spectrum.kind != "amplitude":
        raise AnalysisInputError("peak_near needs an amplitude spectrum")
    f = spectrum.frequencies_hz
    sel = np.nonzero((f >= frequency_hz - halfwidth_hz) & (f <= frequency_hz + halfwidth_hz))[0]
    if sel.size == 0:
        raise AnalysisInputError(
            f"no spectral bin within {frequency_hz:.4g} +/- {halfwidth_hz:.4g} Hz "
            f"(bins every {spectrum.bin_hz:.4g} Hz up to {f[-1]:.4g} Hz)"
        )
    k = int(sel[np.argmax(spectrum.values[sel])])
    freq, amp = _interpolate_peak(f, spectrum.values, k)
    return SpectralPeak(freq, amp, spectrum.bin_hz, spectrum.enbw_hz)


def harmonic_ratios(
    x: np.ndarray,
    sample_rate_hz: float,
    fundamental_hz: float,
    orders: tuple[int, ...] = (2, 3),
    zero_pad_factor: int = 8,
) -> dict[int, float]:
    """Amplitude of the harmonics ``k f`` relative to the fundamental ``f``.

    Each harmonic's amplitude is the refined peak within ``k f +/- max(2 ENBW, 2 % of k f)``; with no harmonic
    in the record the ratio is the noise floor there (small, not zero).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record.
    sample_rate_hz : float
        Sample rate, Hz.
    fundamental_hz : float
        Fundamental frequency, Hz.
    orders : tuple of int
        Harmonic orders (2, 3).

    Returns
    -------
    dict of int to float
        ``{k: A_k / A_1}``; orders above the Nyquist frequency are left out.
    """
    if fundamental_hz <= 0.0:
        raise AnalysisInputError(f"fundamental frequency must be positive, got {fundamental_hz}")
    spec = amplitude_spectrum(x, sample_rate_hz, zero_pad_factor)
    halfwidth = max(2.0 * spec.enbw_hz, 0.02 * fundamental_hz)
    a1 = peak_near(spec, fundamental_hz, halfwidth).amplitude
    if a1 <= 0.0:
        raise AnalysisInputError("no energy at the fundamental")
    out: dict[int, float] = {}
    for k in orders:
        fk = k * fundamental_hz
        if fk + max(2.0 * spec.enbw_hz, 0.02 * fk) > 0.5 * sample_rate_hz:
            continue
        out[int(k)] = peak_near(spec, fk, max(2.0 * spec.enbw_hz, 0.02 * fk)).amplitude / a1
    return out


def band_power(spectrum: Spectrum, fmin_hz: float, fmax_hz: float) -> float:
    """Integral of a PSD over ``[fmin_hz, fmax_hz]`` (the variance in that band), units^2."""
    if spectrum.kind != "psd":
        raise AnalysisInputError("band_power needs a PSD (welch_psd)")
    f = spectrum.frequencies_hz
    sel = (f >= fmin_hz) & (f <= fmax_hz)
    return float(np.sum(spectrum.values[sel]) * spectrum.bin_hz)


def band_analytic_signal(
    x: np.ndarray, sample_rate_hz: float, fmin_hz: float, fmax_hz: float, taper_fraction: float = 0.1
) -> np.ndarray:
    """Band-limited analytic signal: the FFT of ``x`` kept on ``[fmin_hz, fmax_hz]`` (positive frequencies).

    The band's edges are raised-cosine tapers of ``taper_fraction`` of its width (inside the band), which
    limits the ringing of a rectangular cut. The real part is the band-passed record (zero phase), the modulus
    its envelope.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record (mean removed internally).
    sample_rate_hz : float
        Sample rate, Hz.
    fmin_hz, fmax_hz : float
        Band, Hz, ``0 < fmin < fmax < fs / 2``.
    taper_fraction : float
        Taper width as a fraction of the band width, in [0, 0.5].

    Returns
    -------
    ndarray of complex, shape (n,)
    """
    x = check_record(x, sample_rate_hz)
    if not 0.0 < fmin_hz < fmax_hz < 0.5 * sample_rate_hz:
        raise AnalysisInputError(
            f"band [{fmin_hz}, {fmax_hz}] Hz must satisfy 0 < fmin < fmax < fs/2 = {0.5 * sample_rate_hz}"
        )
    n = x.size
    nfft = sp_fft.next_fast_len(n)
    spec = sp_fft.fft(x - x.mean(), nfft)
    f = sp_fft.fftfreq(nfft, 1.0 / sample_rate_hz)
    gain = band_gain(f, fmin_hz, fmax_hz, taper_fraction)
    return sp_fft.ifft(2.0 * spec * gain, nfft)[:n]


def band_gain(f: np.ndarray, fmin_hz: float, fmax_hz: float, taper_fraction: float) -> np.ndarray:
    """Positive-frequency band gain with raised-cosine edges (0 at negative frequencies)."""
    if not 0.0 <= taper_fraction <= 0.5:
        raise AnalysisInputError(f"taper_fraction must be in [0, 0.5], got {taper_fraction}")
    width = fmax_hz - fmin_hz
    tw = taper_fraction * width
    g = ((f >= fmin_hz) & (f <= fmax_hz)).astype(float)
    if tw > 0.0:
        lo = (f >= fmin_hz) & (f < fmin_hz + tw)
        hi = (f > fmax_hz - tw) & (f <= fmax_hz)
        g[lo] = 0.5 * (1.0 - np.cos(np.pi * (f[lo] - fmin_hz) / tw))
        g[hi] = 0.5 * (1.0 - np.cos(np.pi * (fmax_hz - f[hi]) / tw))
    return g
