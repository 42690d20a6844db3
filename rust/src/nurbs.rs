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
}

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
        Projector {
            curve: curve.clone(),
            us,
            pts,
            seg_span,
            breaks,
            boxes,
        }
    }

    /// Nearest segment: (squared distance, segment index, fraction along it).
    fn nearest_segment(&self, q: [f64; 2], skip_span: Option<usize>) -> Option<(f64, usize, f64)> {
        let mut best: Option<(f64, usize, f64)> = None;
        let nseg = self.pts.len() - 1;
        for (bi, bx) in self.boxes.iter().enumerate() {
            let dx = (bx[0] - q[0]).max(0.0).max(q[0] - bx[1]);
            let dy = (bx[2] - q[1]).max(0.0).max(q[1] - bx[3]);
            let lb = dx * dx + dy * dy;
            if let Some((bd, _, _)) = best {
                if lb > bd {
                    continue;
                }
            }
            let s0 = bi * BLOCK;
            let s1 = ((bi + 1) * BLOCK).min(nseg);
            for s in s0..s1 {
                if Some(self.seg_span[s]) == skip_span {
                    continue;
                }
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
                let d2 = d[0] * d[0] + d[1] * d[1];
                if best.is_none_or(|(bd, _, _)| d2 < bd) {
                    best = Some((d2, s, t));
                }
            }
        }
        best
    }

    /// Newton projection restricted to span `s`, starting at `u0`.
    fn refine(&self, q: [f64; 2], s: usize, u0: f64) -> (f64, f64) {
        let (a, b) = (self.breaks[s], self.breaks[s + 1]);
        let dist2 = |u: f64| {
            let p = self.curve.point(u);
            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)
        };
        let mut u = u0.clamp(a, b);
        let mut best_u = u;
        let mut best_d = dist2(u);
        for _ in 0..30 {
            let c = self.curve.derivs(u, 2);
            let r = [c[0][0] - q[0], c[0][1] - q[1]];
            let g = r[0] * c[1][0] + r[1] * c[1][1];
            let h = c[1][0] * c[1][0] + c[1][1] * c[1][1] + r[0] * c[2][0] + r[1] * c[2][1];
            if h <= 0.0 || !h.is_finite() {
                break;
            }
            let un = (u - g / h).clamp(a, b);
            let dn = dist2(un);
            if dn < best_d {
                best_d = dn;
                best_u = un;
            }
            if (un - u).abs() <= 1e-15 * (1.0 + u.abs()) {
                break;
            }
            u = un;
        }
        for e in [a, b] {
            let d = dist2(e);
            if d < best_d {
                best_d = d;
                best_u = e;
            }
        }
        (best_d, best_u)
    }

    /// `(distance, u)` of the nearest curve point to `q`.
    pub fn project(&self, q: [f64; 2]) -> (f64, f64) {
        let Some((_, seg, t)) = self.nearest_segment(q, None) else {
            return (f64::NAN, f64::NAN);
        };
        let u0 = self.us[seg] + t * (self.us[seg + 1] - self.us[seg]);
        let span = self.seg_span[seg];
        let (mut bd, mut bu) = self.refine(q, span, u0);
        // A second candidate from another span guards near self-intersections
        // and corners where the polyline's nearest span is not the curve's.
        if let Some((_, seg2, t2)) = self.nearest_segment(q, Some(span)) {
            let u2 = self.us[seg2] + t2 * (self.us[seg2 + 1] - self.us[seg2]);
            let (d2, uu2) = self.refine(q, self.seg_span[seg2], u2);
            if d2 < bd {
                bd = d2;
                bu = uu2;
            }
        }
        (bd.sqrt(), bu)
    }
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
