//! NURBS curves in the plane (specification §3): validation, exact evaluation
//! by the NURBS Book algorithms (A2.1 span search, A2.3 basis derivatives,
//! A4.2 rational derivatives) and nearest-point projection.

use crate::error::{Error, Result};

/// Highest supported degree.
pub const MAX_DEGREE: usize = 7;

#[derive(Debug, Clone, PartialEq)]
pub struct Nurbs {
    pub degree: usize,
    pub points: Vec<[f64; 2]>,
    pub knots: Vec<f64>,
    pub weights: Vec<f64>,
}

impl Nurbs {
    /// Build and validate a clamped NURBS curve on `[knots[0], knots[last]]`.
    pub fn new(
        degree: usize,
        points: Vec<[f64; 2]>,
        knots: Vec<f64>,
        weights: Vec<f64>,
    ) -> Result<Nurbs> {
        let c = Nurbs {
            degree,
            points,
            knots,
            weights,
        };
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<()> {
        let d = self.degree;
        let np = self.points.len();
        if !(1..=MAX_DEGREE).contains(&d) {
            return Err(Error::contour(
                "degree",
                format!("must be between 1 and {MAX_DEGREE}, got {d}"),
            ));
        }
        if np < d + 1 {
            return Err(Error::contour(
                "points",
                format!(
                    "need at least degree + 1 = {} control points, got {np}",
                    d + 1
                ),
            ));
        }
        for (i, p) in self.points.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(Error::contour(
                    "points",
                    format!("point {i} must be finite, got ({}, {})", p[0], p[1]),
                ));
            }
        }
        if self.weights.len() != np {
            return Err(Error::contour(
                "weights",
                format!(
                    "need one weight per point ({np}), got {}",
                    self.weights.len()
                ),
            ));
        }
        for (i, w) in self.weights.iter().enumerate() {
            if !w.is_finite() || *w <= 0.0 {
                return Err(Error::contour(
                    "weights",
                    format!("weight {i} must be finite and > 0, got {w:?}"),
                ));
            }
        }
        let nk = self.knots.len();
        if nk != np + d + 1 {
            return Err(Error::contour(
                "knots",
                format!("need points + degree + 1 = {} knots, got {nk}", np + d + 1),
            ));
        }
        for (i, k) in self.knots.iter().enumerate() {
            if !k.is_finite() {
                return Err(Error::contour(
                    "knots",
                    format!("knot {i} must be finite, got {k:?}"),
                ));
            }
        }
        for i in 1..nk {
            if self.knots[i] < self.knots[i - 1] {
                return Err(Error::contour(
                    "knots",
                    format!(
                        "must be non-decreasing, but knot {i} = {} < knot {} = {}",
                        self.knots[i],
                        i - 1,
                        self.knots[i - 1]
                    ),
                ));
            }
        }
        let first = self.knots[0];
        let last = self.knots[nk - 1];
        if last <= first {
            return Err(Error::contour(
                "knots",
                format!("must span a non-empty interval, got [{first}, {last}]"),
            ));
        }
        for i in 0..=d {
            if self.knots[i] != first || self.knots[nk - 1 - i] != last {
                return Err(Error::contour(
                    "knots",
                    format!(
                        "must be clamped: the first and last {} knots must be equal",
                        d + 1
                    ),
                ));
            }
        }
        // Interior multiplicity at most d (a larger one breaks the curve).
        let mut i = d + 1;
        while i < nk - d - 1 {
            let mut j = i;
            while j + 1 < nk - d - 1 && self.knots[j + 1] == self.knots[i] {
                j += 1;
            }
            let mult = j - i + 1;
            if mult > d {
                return Err(Error::contour(
                    "knots",
                    format!(
                        "interior knot {} has multiplicity {mult} > degree {d}",
                        self.knots[i]
                    ),
                ));
            }
            i = j + 1;
        }
        Ok(())
    }

    pub fn domain(&self) -> (f64, f64) {
        (self.knots[0], self.knots[self.knots.len() - 1])
    }

    /// Knot span index (NURBS Book A2.1).
    pub fn find_span(&self, u: f64) -> usize {
        let n = self.points.len() - 1;
        let p = self.degree;
        let k = &self.knots;
        if u >= k[n + 1] {
            return n;
        }
        if u <= k[p] {
            return p;
        }
        let (mut low, mut high) = (p, n + 1);
        let mut mid = (low + high) / 2;
        while u < k[mid] || u >= k[mid + 1] {
            if u < k[mid] {
                high = mid;
            } else {
                low = mid;
            }
            mid = (low + high) / 2;
        }
        mid
    }

    /// Basis functions and derivatives up to order `nd` at span `span`
    /// (NURBS Book A2.3). Returns ders[k][j] for k = 0..=nd, j = 0..=p.
    fn basis_ders(&self, span: usize, u: f64, nd: usize, ders: &mut [[f64; 8]; 3]) {
        let p = self.degree;
        debug_assert!(p < 8 && nd <= 2);
        let k = &self.knots;
        let mut ndu = [[0.0f64; 8]; 8];
        let mut left = [0.0f64; 8];
        let mut right = [0.0f64; 8];
        ndu[0][0] = 1.0;
        for j in 1..=p {
            left[j] = u - k[span + 1 - j];
            right[j] = k[span + j] - u;
            let mut saved = 0.0;
            for r in 0..j {
                ndu[j][r] = right[r + 1] + left[j - r];
                let temp = ndu[r][j - 1] / ndu[j][r];
                ndu[r][j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j][j] = saved;
        }
        for j in 0..=p {
            ders[0][j] = ndu[j][p];
        }
        let mut a = [[0.0f64; 8]; 2];
        for r in 0..=p {
            let (mut s1, mut s2) = (0usize, 1usize);
            a[0][0] = 1.0;
            for kk in 1..=nd.min(p) {
                let mut d = 0.0;
                let rk = r as isize - kk as isize;
                let pk = p - kk;
                if r >= kk {
                    a[s2][0] = a[s1][0] / ndu[pk + 1][rk as usize];
                    d = a[s2][0] * ndu[rk as usize][pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if (r as isize - 1) <= pk as isize {
                    kk - 1
                } else {
                    p - r
                };
                for j in j1..=j2 {
                    let idx = (rk + j as isize) as usize;
                    a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][idx];
                    d += a[s2][j] * ndu[idx][pk];
                }
                if r <= pk {
                    a[s2][kk] = -a[s1][kk - 1] / ndu[pk + 1][r];
                    d += a[s2][kk] * ndu[r][pk];
                }
                ders[kk][r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        let mut fac = p as f64;
        for kk in 1..=nd.min(p) {
            for j in 0..=p {
                ders[kk][j] *= fac;
            }
            fac *= (p - kk) as f64;
        }
        for kk in (p + 1)..=nd {
            for j in 0..=p {
                ders[kk][j] = 0.0;
            }
        }
    }

    /// Point and derivatives up to order `nd` (<= 2) at `u` (A4.2).
    /// `u` is clamped to the domain.
    pub fn derivs(&self, u: f64, nd: usize) -> [[f64; 2]; 3] {
        let (a, b) = self.domain();
        let u = u.clamp(a, b);
        let p = self.degree;
        let span = self.find_span(u);
        let mut ders = [[0.0f64; 8]; 3];
        self.basis_ders(span, u, nd, &mut ders);
        // Homogeneous derivatives A^(k) = sum N^(k) w P, w^(k) = sum N^(k) w.
        let mut aw = [[0.0f64; 2]; 3];
        let mut ww = [0.0f64; 3];
        for kk in 0..=nd {
            for j in 0..=p {
                let i = span - p + j;
                let w = self.weights[i];
                let n = ders[kk][j];
                aw[kk][0] += n * w * self.points[i][0];
                aw[kk][1] += n * w * self.points[i][1];
                ww[kk] += n * w;
            }
        }
        let mut ck = [[0.0f64; 2]; 3];
        for kk in 0..=nd {
            let mut v = aw[kk];
            for i in 1..=kk {
                let bin = binom(kk, i);
                v[0] -= bin * ww[i] * ck[kk - i][0];
                v[1] -= bin * ww[i] * ck[kk - i][1];
            }
            ck[kk] = [v[0] / ww[0], v[1] / ww[0]];
        }
        ck
    }

    pub fn point(&self, u: f64) -> [f64; 2] {
        self.derivs(u, 0)[0]
    }

    /// Distinct knot values (span boundaries) inside the domain.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut v: Vec<f64> = Vec::new();
        for &k in &self.knots {
            if v.last().is_none_or(|&l| k > l) {
                v.push(k);
            }
        }
        v
    }
}

fn binom(n: usize, k: usize) -> f64 {
    match (n, k) {
        (_, 0) => 1.0,
        (2, 1) => 2.0,
        (n, k) if n == k => 1.0,
        _ => {
            let mut r = 1.0;
            for i in 0..k {
                r = r * (n - i) as f64 / (i + 1) as f64;
            }
            r
        }
    }
}

/// Nearest-point projection onto a curve: a dense polyline finds the
/// candidate spans, Newton on `(C(u) - P) . C'(u) = 0` refines inside each.
#[derive(Debug, Clone)]
pub struct Projector {
    curve: Nurbs,
    us: Vec<f64>,
    pts: Vec<[f64; 2]>,
    /// Span (breakpoint interval) index of each polyline segment.
    seg_span: Vec<usize>,
    breaks: Vec<f64>,
    /// Bounding boxes of blocks of `BLOCK` segments: (xmin, xmax, ymin, ymax).
    boxes: Vec<[f64; 4]>,
    /// The curve's point at each breakpoint.
    break_pts: Vec<[f64; 2]>,
    /// A bound on the distance between the curve and its polyline: the
    /// largest distance from a curve point to its segment's chord, sampled
    /// at `SAG_SAMPLES` interior points of every segment, doubled.
    sag: f64,
}

/// Interior points per segment sampled for the polyline's deviation bound.
const SAG_SAMPLES: usize = 7;

const BLOCK: usize = 32;

impl Projector {
    pub fn new(curve: &Nurbs, per_span: usize) -> Projector {
        let breaks = curve.breakpoints();
        let mut us = Vec::new();
        let mut seg_span = Vec::new();
        for s in 0..breaks.len() - 1 {
            let (a, b) = (breaks[s], breaks[s + 1]);
            for i in 0..per_span {
                us.push(a + (b - a) * i as f64 / per_span as f64);
                seg_span.push(s);
            }
        }
        us.push(*breaks.last().unwrap_or(&1.0));
        let pts: Vec<[f64; 2]> = us.iter().map(|&u| curve.point(u)).collect();
        let nseg = pts.len() - 1;
        let mut boxes = Vec::new();
        let mut b0 = 0;
        while b0 < nseg {
            let b1 = (b0 + BLOCK).min(nseg);
            let mut bx = [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in &pts[b0..=b1] {
                bx[0] = bx[0].min(p[0]);
                bx[1] = bx[1].max(p[0]);
                bx[2] = bx[2].min(p[1]);
                bx[3] = bx[3].max(p[1]);
            }
            boxes.push(bx);
            b0 = b1;
        }
        let mut sag: f64 = 0.0;
        for s in 0..nseg {
            let (a, b) = (pts[s], pts[s + 1]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            for k in 1..=SAG_SAMPLES {
                let f = k as f64 / (SAG_SAMPLES + 1) as f64;
                let p = curve.point(us[s] + f * (us[s + 1] - us[s]));
                let ap = [p[0] - a[0], p[1] - a[1]];
                let t = if l2 > 0.0 {
                    ((ap[0] * ab[0] + ap[1] * ab[1]) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                sag = sag.max((ap[0] - t * ab[0]).hypot(ap[1] - t * ab[1]));
            }
        }
        // Doubled for the deviation between samples; plus a rounding floor
        // relative to the curve's extent.
        let extent = boxes.iter().fold(0.0f64, |m, b| {
            m.max(b[0].abs())
                .max(b[1].abs())
                .max(b[2].abs())
                .max(b[3].abs())
        });
        let sag = 2.0 * sag + 1e-12 * extent;
        let break_pts = breaks.iter().map(|&u| curve.point(u)).collect();
        Projector {
            curve: curve.clone(),
            us,
            pts,
            seg_span,
            breaks,
            boxes,
            break_pts,
            sag,
        }
    }

    /// Squared distance from `q` to segment `s` and the fraction along it.
    #[inline]
    fn segment_distance(&self, q: [f64; 2], s: usize) -> (f64, f64) {
        let a = self.pts[s];
        let b = self.pts[s + 1];
        let ab = [b[0] - a[0], b[1] - a[1]];
        let aq = [q[0] - a[0], q[1] - a[1]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1];
        let t = if l2 > 0.0 {
            ((aq[0] * ab[0] + aq[1] * ab[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = [aq[0] - t * ab[0], aq[1] - t * ab[1]];
        (d[0] * d[0] + d[1] * d[1], t)
    }

    /// Nearest segment: (squared distance, segment index, fraction along
    /// it). `seed`, a segment likely to be near (the previous answer of a
    /// sequence of nearby points), starts the search: its distance prunes
    /// the blocks that cannot hold a nearer one. The answer is the nearest
    /// segment with or without a seed; only among segments at exactly the
    /// same distance may the seed change which one is returned.
    ///
    /// `within`: only segments at a squared distance below it count (None
    /// when there is none).
    fn nearest_segment(
        &self,
        q: [f64; 2],
        skip_span: Option<usize>,
        seed: Option<usize>,
        within: f64,
    ) -> Option<(f64, usize, f64)> {
        let nseg = self.pts.len() - 1;
        let mut best: Option<(f64, usize, f64)> = seed
            .filter(|&s| s < nseg && Some(self.seg_span[s]) != skip_span)
            .map(|s| {
                let (d2, t) = self.segment_distance(q, s);
                (d2, s, t)
            })
            .filter(|&(d2, _, _)| d2 < within);
        for (bi, bx) in self.boxes.iter().enumerate() {
            let dx = (bx[0] - q[0]).max(0.0).max(q[0] - bx[1]);
            let dy = (bx[2] - q[1]).max(0.0).max(q[1] - bx[3]);
            let lb = dx * dx + dy * dy;
            if lb > best.map_or(within, |(bd, _, _)| bd) {
                continue;
            }
            let s0 = bi * BLOCK;
            let s1 = ((bi + 1) * BLOCK).min(nseg);
            for s in s0..s1 {
                if Some(self.seg_span[s]) == skip_span {
                    continue;
                }
                let (d2, t) = self.segment_distance(q, s);
                if d2 < best.map_or(within, |(bd, _, _)| bd) {
                    best = Some((d2, s, t));
                }
            }
        }
        best
    }

    /// Newton projection restricted to span `s`, starting at `u0`.
    fn refine(&self, q: [f64; 2], s: usize, u0: f64) -> (f64, f64) {
        let (a, b) = (self.breaks[s], self.breaks[s + 1]);
        let dist2 = |p: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
        let mut u = u0.clamp(a, b);
        let mut best_u = u;
        let mut best_d = f64::INFINITY;
        // Each iterate's distance comes from the derivatives evaluated there
        // (one curve evaluation per Newton step); the last iterate, if the
        // loop leaves before evaluating it, is evaluated on its own.
        let mut pending = true;
        for _ in 0..30 {
            let c = self.curve.derivs(u, 2);
            let r = [c[0][0] - q[0], c[0][1] - q[1]];
            let d = r[0] * r[0] + r[1] * r[1];
            if d < best_d {
                best_d = d;
                best_u = u;
            }
            pending = false;
            let g = r[0] * c[1][0] + r[1] * c[1][1];
            let h = c[1][0] * c[1][0] + c[1][1] * c[1][1] + r[0] * c[2][0] + r[1] * c[2][1];
            if h <= 0.0 || !h.is_finite() {
                break;
            }
            let un = (u - g / h).clamp(a, b);
            let done = (un - u).abs() <= 1e-15 * (1.0 + u.abs());
            u = un;
            pending = true;
            if done {
                break;
            }
        }
        if pending {
            let d = dist2(self.curve.point(u));
            if d < best_d {
                best_d = d;
                best_u = u;
            }
        }
        // The span's ends (their points kept from construction).
        for (e, p) in [(a, self.break_pts[s]), (b, self.break_pts[s + 1])] {
            let d = dist2(p);
            if d < best_d {
                best_d = d;
                best_u = e;
            }
        }
        (best_d, best_u)
    }

    /// `(distance, u)` of the nearest curve point to `q`.
    pub fn project(&self, q: [f64; 2]) -> (f64, f64) {
        let (d, u, _) = self.project_seeded(q, Seeds::default());
        (d, u)
    }

    /// [`Projector::project`] of each point of a sequence in turn, each
    /// search seeded with the segments the previous point's answer came
    /// from (a trajectory's samples lie close together, so the seeds prune
    /// nearly every block). The distances are [`Projector::project`]'s:
    /// the searches find the same nearest segments, and can differ only in
    /// which of two segments at exactly the same distance they keep.
    pub fn project_sequence<'a>(
        &'a self,
        qs: impl IntoIterator<Item = [f64; 2]> + 'a,
    ) -> impl Iterator<Item = (f64, f64)> + 'a {
        qs.into_iter().scan(Seeds::default(), move |seeds, q| {
            let (d, u, next) = self.project_seeded(q, *seeds);
            *seeds = next;
            Some((d, u))
        })
    }

    fn project_seeded(&self, q: [f64; 2], seeds: Seeds) -> (f64, f64, Seeds) {
        let Some((_, seg, t)) = self.nearest_segment(q, None, seeds.first, f64::INFINITY) else {
            return (f64::NAN, f64::NAN, Seeds::default());
        };
        let u0 = self.us[seg] + t * (self.us[seg + 1] - self.us[seg]);
        let span = self.seg_span[seg];
        let (mut bd, mut bu) = self.refine(q, span, u0);
        // A second candidate from another span guards near self-intersections
        // and corners where the polyline's nearest span is not the curve's.
        // A span none of whose segments comes within `sag` of the distance
        // found holds no nearer curve point, so only such segments count.
        let reach = bd.sqrt() + self.sag;
        let second = self.nearest_segment(q, Some(span), seeds.second, reach * reach);
        if let Some((_, seg2, t2)) = second {
            let u2 = self.us[seg2] + t2 * (self.us[seg2 + 1] - self.us[seg2]);
            let (d2, uu2) = self.refine(q, self.seg_span[seg2], u2);
            if d2 < bd {
                bd = d2;
                bu = uu2;
            }
        }
        let next = Seeds {
            first: Some(seg),
            second: second.map(|(_, s2, _)| s2).or(seeds.second),
        };
        (bd.sqrt(), bu, next)
    }
}

/// The segments a projection starts its two searches from.
#[derive(Debug, Clone, Copy, Default)]
struct Seeds {
    first: Option<usize>,
    second: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle() -> Nurbs {
        Nurbs::new(
            2,
            vec![
                [0.0, 0.0],
                [0.0, 25000.0],
                [-50000.0, 25000.0],
                [-50000.0, 0.0],
                [-50000.0, -25000.0],
                [0.0, -25000.0],
                [0.0, 0.0],
            ],
            vec![0.0, 0.0, 0.0, 0.25, 0.5, 0.5, 0.75, 1.0, 1.0, 1.0],
            vec![1.0, 0.5, 0.5, 1.0, 0.5, 0.5, 1.0],
        )
        .unwrap()
    }

    #[test]
    fn circle_radius_everywhere() {
        let c = circle();
        for i in 0..=1000 {
            let p = c.point(i as f64 / 1000.0);
            let r = ((p[0] + 25000.0).powi(2) + p[1].powi(2)).sqrt();
            assert!((r - 25000.0).abs() < 1e-9 * 25000.0, "{r}");
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let c = circle();
        for &u in &[0.1, 0.3, 0.6, 0.9] {
            let d = c.derivs(u, 2);
            let h = 1e-6;
            let p1 = c.point(u + h);
            let p0 = c.point(u - h);
            for k in 0..2 {
                let fd = (p1[k] - p0[k]) / (2.0 * h);
                assert!((fd - d[1][k]).abs() < 1e-4 * (1.0 + d[1][k].abs()));
            }
            let d1p = c.derivs(u + h, 1)[1];
            let d1m = c.derivs(u - h, 1)[1];
            for k in 0..2 {
                let fd = (d1p[k] - d1m[k]) / (2.0 * h);
                assert!((fd - d[2][k]).abs() < 1e-4 * (1.0 + d[2][k].abs()));
            }
        }
    }

    #[test]
    fn projection_onto_circle_closed_form() {
        let c = circle();
        let pr = Projector::new(&c, 64);
        for i in 0..100 {
            let ang = i as f64 * 0.37;
            let rad = 25000.0 + 300.0 * (i as f64 * 1.3).sin();
            let q = [-25000.0 + rad * ang.cos(), rad * ang.sin()];
            let (d, _) = pr.project(q);
            assert!(
                (d - (rad - 25000.0).abs()).abs() < 1e-6,
                "{d} vs {}",
                rad - 25000.0
            );
        }
    }

    /// The nearest of `n + 1` evenly spaced curve points: a brute-force
    /// reference, exact to the sampling's resolution.
    fn brute_force(q: [f64; 2], dense: &[[f64; 2]]) -> f64 {
        dense
            .iter()
            .map(|p| (p[0] - q[0]).hypot(p[1] - q[1]))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn sequences_project_as_single_points_do() {
        use crate::contours::{contour, Variant, CONTOUR_NAMES};
        for name in CONTOUR_NAMES {
            let c = contour(name, Variant::Corrected).unwrap();
            let pr = Projector::new(&c, 128);
            let dense: Vec<[f64; 2]> = (0..=400_000).map(|i| c.point(i as f64 / 4e5)).collect();
            // A trajectory along the curve, offset along the normal by up
            // to 2 mm either side and lagging along it, as tracking errors do.
            let n = 20_000;
            let qs: Vec<[f64; 2]> = (0..n)
                .map(|k| {
                    let u = (k as f64 / n as f64 - 0.002).clamp(0.0, 1.0);
                    let d = c.derivs(u, 1);
                    let len = d[1][0].hypot(d[1][1]).max(1e-300);
                    let off = 2000.0 * (k as f64 * 0.0031).sin() * (k as f64 * 0.00047).cos();
                    [d[0][0] - off * d[1][1] / len, d[0][1] + off * d[1][0] / len]
                })
                .collect();
            let seq: Vec<(f64, f64)> = pr.project_sequence(qs.iter().copied()).collect();
            let mut same = 0;
            for (k, (&q, &(d, u))) in qs.iter().zip(&seq).enumerate() {
                let (d1, _) = pr.project(q);
                same += usize::from(d == d1);
                assert!(
                    (d - d1).abs() <= 1e-9 * (1.0 + d1),
                    "{name} sample {k}: {d} vs {d1}"
                );
                // The answer's point is at the stated distance.
                let p = c.point(u);
                assert!(((p[0] - q[0]).hypot(p[1] - q[1]) - d).abs() <= 1e-6);
                if k % 97 == 0 {
                    let b = brute_force(q, &dense);
                    assert!(
                        d <= b + 1e-6 && d >= b - 2.0,
                        "{name} sample {k}: {d} vs brute {b}"
                    );
                }
            }
            // Only exact ties between segments may resolve differently.
            assert!(same * 1000 >= 999 * n, "{name}: {same} of {n} identical");
        }
    }

    #[test]
    fn points_near_corners_find_the_nearer_span() {
        // Inside and outside the star's and the heart's sharp corners the
        // nearest span is not always the polyline's nearest: the bound on
        // the polyline's deviation must keep the second span's search.
        use crate::contours::{contour, Variant};
        for name in ["star", "heart", "bow"] {
            let c = contour(name, Variant::Corrected).unwrap();
            let pr = Projector::new(&c, 128);
            let dense: Vec<[f64; 2]> = (0..=400_000).map(|i| c.point(i as f64 / 4e5)).collect();
            for &b in pr.breaks.iter() {
                let p = c.point(b);
                for k in 0..64 {
                    let ang = k as f64 * 0.1963;
                    for r in [0.5, 3.0, 20.0, 150.0] {
                        let q = [p[0] + r * ang.cos(), p[1] + r * ang.sin()];
                        let (d, _) = pr.project(q);
                        let bf = brute_force(q, &dense);
                        assert!(d <= bf + 1e-6, "{name} break {b} r {r}: {d} vs brute {bf}");
                    }
                }
            }
        }
    }

    #[test]
    fn validation_messages() {
        let c = circle();
        let mut w = c.weights.clone();
        w.pop();
        let e = Nurbs::new(2, c.points.clone(), c.knots.clone(), w).unwrap_err();
        assert_eq!(e.field, "weights");
        let mut k = c.knots.clone();
        k[4] = 0.1;
        let e = Nurbs::new(2, c.points.clone(), k, c.weights.clone()).unwrap_err();
        assert_eq!(e.field, "knots");
        let e = Nurbs::new(2, c.points[..2].to_vec(), vec![0.0; 5], vec![1.0; 2]).unwrap_err();
        assert_eq!(e.field, "points");
    }
}
