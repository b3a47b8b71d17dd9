//! Surface patches of what stands on the support plane, split where objects meet: the cue
//! that separates touching neighbours in clutter.
//!
//! Two touching objects meet along a depth discontinuity (one in front of the other) or along
//! a concave crease (a can on a can, two cans side by side, a can on a bowl's floor), while
//! the faces of one object meet along convex edges or curve smoothly. This is the local
//! convexity criterion of S. C. Stein, M. Schoeler, J. Papon and F. Wörgötter, "Object
//! Partitioning using Local Convexity" (CVPR 2014; LCCP in the Point Cloud Library), applied
//! on the cut's grid of cells instead of supervoxels: with outward (camera-facing) normals
//! n₁, n₂ at points p₁, p₂ a short distance apart, the connection is concave when
//! (n₂ − n₁)·(p₂ − p₁) < 0 and the normals differ by more than [`CREASE_DEG`].
//!
//! Normals are taken over about a centimetre ([`NORMAL_SPAN_M`]) so that sensor noise does
//! not make creases; cells in a crease band and steps in depth end a patch. The patches are
//! what the graph cut is told about the target: which of them the prompt's object is made of
//! ([`choose`]), and which belong to other objects.

use nalgebra::Vector3;

/// Angle between the normals across a concave connection above which it is an object
/// boundary. Smoothly curved inner surfaces (a bowl of 7 cm radius bends 8° over a
/// centimetre) stay below it; a can's wall meeting the top of the can it stands on (90°)
/// is far above it.
pub const CREASE_DEG: f64 = 25.0;
/// Distance over which normals and creases are measured.
pub const NORMAL_SPAN_M: f64 = 0.01;
/// A depth step between neighbouring cells larger than this (plus what a steep surface's
/// slope allows) ends a patch.
const STEP_M: f64 = 0.004;
/// Weight of the share of a set's cells outside the cut's domain against its box's IoU with
/// the prompt: a patch mostly outside the prompt box is a neighbour the box only clips.
const SPILL_PENALTY: f64 = 1.5;
/// A patch is split at a bridge when the narrowest connection between the prompt box's core
/// and the patch's cells outside the cut's domain is at most this share of where the patch
/// crosses the domain's edge: two objects merged through a few cells (two touching cans
/// whose crease band stops short of their tops), not one object the box only clips.
const BRIDGE_SHARE: f64 = 0.35;
/// A patch joins the target when it improves the fit to the prompt box by at least this much
/// (a few pixels of a neighbour in the box's corner do not).
const MIN_GAIN: f64 = 0.02;
/// Slope allowance: the depth change per lateral metre of a surface seen at up to about 80°
/// from face-on.
pub(super) const STEEP: f64 = 6.0;

/// A grid of cells with their 3D points (color camera frame).
pub struct Grid<'a> {
    pub w: usize,
    pub h: usize,
    pub point: &'a [Option<Vector3<f64>>],
    /// Metres across one cell per metre of depth (cell size in pixels / focal length).
    pub cell_per_m: f64,
}

/// The patches of one grid.
#[derive(Debug, Clone, Default)]
pub struct Surfaces {
    /// Patch id + 1 per cell (0: no patch: no depth, on the plane, or in a crease band).
    pub patch: Vec<u32>,
    /// The cell lies in a concave crease band.
    pub crease: Vec<bool>,
    /// Cells per patch.
    pub sizes: Vec<usize>,
}

impl Surfaces {
    pub fn count(&self) -> usize {
        self.sizes.len()
    }
}

impl Grid<'_> {
    fn at(&self, x: i64, y: i64) -> Option<Vector3<f64>> {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return None;
        }
        self.point[y as usize * self.w + x as usize]
    }

    /// Cells spanning [`NORMAL_SPAN_M`] at depth z.
    fn stride(&self, z: f64) -> i64 {
        (NORMAL_SPAN_M / (z * self.cell_per_m).max(1e-9))
            .round()
            .clamp(1.0, 8.0) as i64
    }

    /// Whether two neighbouring cells' points are continuous in depth.
    fn continuous(&self, a: &Vector3<f64>, b: &Vector3<f64>, cells: f64) -> bool {
        let z = 0.5 * (a.z + b.z);
        let lateral = cells * z * self.cell_per_m;
        (a.z - b.z).abs() <= STEP_M + 0.004 * z + STEEP * lateral
    }
}

/// Camera-facing unit normals from central differences over [`NORMAL_SPAN_M`], averaged
/// over each cell's 3x3 neighbourhood.
pub fn normals(g: &Grid<'_>) -> Vec<Option<Vector3<f64>>> {
    let mut raw = vec![None; g.w * g.h];
    for y in 0..g.h as i64 {
        for x in 0..g.w as i64 {
            let Some(p) = g.at(x, y) else { continue };
            let k = g.stride(p.z);
            let diff = |dx: i64, dy: i64| -> Option<Vector3<f64>> {
                let ok = |q: &Vector3<f64>| g.continuous(&p, q, k as f64);
                let fwd = g.at(x + dx * k, y + dy * k).filter(ok);
                let back = g.at(x - dx * k, y - dy * k).filter(ok);
                match (fwd, back) {
                    (Some(f), Some(b)) => Some(f - b),
                    (Some(f), None) => Some(f - p),
                    (None, Some(b)) => Some(p - b),
                    (None, None) => None,
                }
            };
            let (Some(a), Some(b)) = (diff(1, 0), diff(0, 1)) else {
                continue;
            };
            let mut n = a.cross(&b);
            if n.norm() < 1e-12 {
                continue;
            }
            n.normalize_mut();
            if n.dot(&p) > 0.0 {
                n = -n;
            }
            raw[y as usize * g.w + x as usize] = Some(n);
        }
    }
    let mut out = vec![None; g.w * g.h];
    for y in 0..g.h as i64 {
        for x in 0..g.w as i64 {
            let i = y as usize * g.w + x as usize;
            let Some(p) = g.point[i] else { continue };
            let mut sum = Vector3::zeros();
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= g.w as i64 || ny >= g.h as i64 {
                        continue;
                    }
                    let j = ny as usize * g.w + nx as usize;
                    if let (Some(n), Some(q)) = (raw[j], g.point[j]) {
                        if g.continuous(&p, &q, 1.0) {
                            sum += n;
                        }
                    }
                }
            }
            if sum.norm() > 1e-9 {
                out[i] = Some(sum.normalize());
            }
        }
    }
    out
}

/// Whether the connection from (p1, n1) to (p2, n2) is a concave crease.
pub fn concave(p1: &Vector3<f64>, n1: &Vector3<f64>, p2: &Vector3<f64>, n2: &Vector3<f64>) -> bool {
    let cos = n1.dot(n2).clamp(-1.0, 1.0);
    (n2 - n1).dot(&(p2 - p1)) < 0.0 && cos < CREASE_DEG.to_radians().cos()
}

/// Splits the cells that `standing` marks into patches: 4-connected cells continuous in
/// depth, outside every concave crease band.
pub fn patches(g: &Grid<'_>, standing: &[bool]) -> Surfaces {
    let n = normals(g);
    let mut crease = vec![false; g.w * g.h];
    let standing_at = |x: i64, y: i64| standing[y as usize * g.w + x as usize];
    for y in 0..g.h as i64 {
        for x in 0..g.w as i64 {
            let i = y as usize * g.w + x as usize;
            if !standing[i] {
                continue;
            }
            let Some(p) = g.point[i] else { continue };
            let k = g.stride(p.z);
            for (dx, dy) in [(1i64, 0i64), (0, 1), (1, 1), (1, -1)] {
                let (ax, ay, bx, by) = (x - dx * k, y - dy * k, x + dx * k, y + dy * k);
                let (Some(pa), Some(pb)) = (g.at(ax, ay), g.at(bx, by)) else {
                    continue;
                };
                let (Some(na), Some(nb)) = (
                    n[ay as usize * g.w + ax as usize],
                    n[by as usize * g.w + bx as usize],
                ) else {
                    continue;
                };
                // Where an object meets the support plane is not a boundary between objects.
                if !standing_at(ax, ay) || !standing_at(bx, by) {
                    continue;
                }
                if g.continuous(&pa, &p, k as f64)
                    && g.continuous(&p, &pb, k as f64)
                    && concave(&pa, &na, &pb, &nb)
                {
                    crease[i] = true;
                    break;
                }
            }
        }
    }
    let mut patch = vec![0u32; g.w * g.h];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..g.w * g.h {
        if patch[start] != 0 || !standing[start] || crease[start] || g.point[start].is_none() {
            continue;
        }
        let id = sizes.len() as u32 + 1;
        patch[start] = id;
        stack.push(start);
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = ((i % g.w) as i64, (i / g.w) as i64);
            let p = g.point[i].unwrap_or_default();
            for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= g.w as i64 || ny >= g.h as i64 {
                    continue;
                }
                let j = ny as usize * g.w + nx as usize;
                if patch[j] != 0 || !standing[j] || crease[j] {
                    continue;
                }
                if let Some(q) = g.point[j] {
                    if g.continuous(&p, &q, 1.0) {
                        patch[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        sizes.push(size);
    }
    Surfaces {
        patch,
        crease,
        sizes,
    }
}

/// How the cut is told about the target's patches.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Choice {
    /// Cells of the patches the target is made of.
    pub target: Vec<bool>,
    /// Cells of patches of other objects: neighbours reaching out of the target's box, and
    /// objects lying in front of it or in it.
    pub other: Vec<bool>,
    /// How many patches each holds.
    pub target_patches: usize,
    pub other_patches: usize,
}

/// Where each cell is, for [`choose`]: its colour-pixel centre and whether it lies in the
/// prompt box and in the cut's domain.
pub struct Layout<'a> {
    pub centre: &'a dyn Fn(usize) -> (f64, f64),
    pub in_box: &'a [bool],
    pub domain: &'a [bool],
    /// Cells holding a seed (a `--point`).
    pub seeds: &'a [usize],
    /// Each cell's colour (RGB, 0–255).
    pub colour: &'a [[f64; 3]],
}

/// Per patch: the box of its cells' centres within the cut's domain, and its cells in and
/// out of the domain.
type PatchStats = (Vec<[f64; 4]>, Vec<usize>, Vec<usize>);

fn patch_stats(s: &Surfaces, at: &Layout<'_>, count: usize) -> PatchStats {
    let empty = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut bbox = vec![empty; count];
    let (mut inside, mut outside) = (vec![0usize; count], vec![0usize; count]);
    for (i, &p) in s.patch.iter().enumerate() {
        if p == 0 {
            continue;
        }
        let k = p as usize - 1;
        if at.domain[i] {
            inside[k] += 1;
            let (u, v) = (at.centre)(i);
            let b = &mut bbox[k];
            *b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
        } else {
            outside[k] += 1;
        }
    }
    (bbox, inside, outside)
}

/// The box around the boxes of a set of patches.
fn union_box(set: &[usize], bbox: &[[f64; 4]]) -> [f64; 4] {
    set.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, &k| {
            let c = &bbox[k];
            [
                b[0].min(c[0]),
                b[1].min(c[1]),
                b[2].max(c[2]),
                b[3].max(c[3]),
            ]
        },
    )
}

/// The patches the prompt's object is made of: the set whose box (within the cut's domain)
/// fits the prompt box best, less a penalty for what spills far out of the domain (a
/// neighbour that the box only clips), grown greedily from the best single patch (or the
/// patch under a seed), never into a patch of a touching neighbour's colour
/// ([`PatchColours::closer_to`]). Patches too small to matter are left to colour.
pub fn choose(g: &Grid<'_>, s: &Surfaces, at: &Layout<'_>, roi: &[f64; 4]) -> Choice {
    let split = split_at_bridges(g, s, at, roi);
    let s = &split;
    let n = g.w * g.h;
    let count = s.count();
    let boxed = at.in_box.iter().filter(|b| **b).count().max(1);
    let min_cells = (boxed / 200).max(4);
    let (bbox, inside, outside) = patch_stats(s, at, count);
    let usable: Vec<usize> = (0..count).filter(|&k| inside[k] >= min_cells).collect();
    let fit = |set: &[usize]| -> f64 {
        let tin: usize = set.iter().map(|&k| inside[k]).sum();
        let tout: usize = set.iter().map(|&k| outside[k]).sum();
        let spill = tout as f64 / (tin + tout).max(1) as f64;
        crate::geometry::box_iou(&union_box(set, &bbox), roi) - SPILL_PENALTY * spill
    };
    let seeded: Vec<usize> = at
        .seeds
        .iter()
        .filter_map(|&i| s.patch.get(i).copied())
        .filter(|p| *p != 0)
        .map(|p| p as usize - 1)
        .collect();
    let mut set: Vec<usize> = if seeded.is_empty() {
        match usable
            .iter()
            .copied()
            .max_by(|a, b| fit(&[*a]).total_cmp(&fit(&[*b])))
        {
            Some(k) => vec![k],
            None => {
                return Choice {
                    target: vec![false; n],
                    other: vec![false; n],
                    ..Choice::default()
                }
            }
        }
    } else {
        seeded
    };
    set.sort_unstable();
    set.dedup();
    let mut score = fit(&set);
    let colours = PatchColours::of(s, at, count);
    // Neighbours: patches reaching far out of the cut's domain (as for `other_set` below).
    let neighbours: Vec<usize> = (0..count)
        .filter(|&k| {
            let total = inside[k] + outside[k];
            total >= min_cells && outside[k] * 10 >= total * 3
        })
        .collect();
    let neighbours_part = |set: &[usize], k: usize| {
        neighbours.iter().any(|&j| {
            j != k
                && !set.contains(&j)
                && colours.closer_to(k, j, set)
                && touches(g, s, &[j], k as u32 + 1)
        })
    };
    // The patches touching the set, and of those the ones a touching neighbour outside the
    // set claims. A neighbour's claim lapses when the neighbour joins the set (a patch that
    // reaches out of the domain may be the target's own, the chuck of a drill touching a
    // mug): refusals are judged against the set as it stands.
    let claimed = |set: &[usize]| -> (Vec<usize>, Vec<usize>) {
        usable
            .iter()
            .copied()
            .filter(|k| !set.contains(k))
            .filter(|&k| touches(g, s, set, k as u32 + 1))
            .partition(|&k| neighbours_part(set, k))
    };
    loop {
        let (_, ours) = claimed(&set);
        let best = ours
            .iter()
            .map(|&k| {
                let mut t = set.clone();
                t.push(k);
                (k, fit(&t))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((k, f)) if f > score + MIN_GAIN => {
                set.push(k);
                score = f;
            }
            _ => break,
        }
    }
    let (refused, _) = claimed(&set);
    let b = union_box(&set, &bbox);
    let (gw, gh) = (0.05 * (b[2] - b[0]), 0.05 * (b[3] - b[1]));
    let grown = [b[0] - gw, b[1] - gh, b[2] + gw, b[3] + gh];
    let in_grown = |i: usize| {
        let (u, v) = (at.centre)(i);
        u >= grown[0] && u <= grown[2] && v >= grown[1] && v <= grown[3]
    };
    // Patches of other objects: those reaching out of the target's box, and those within it
    // that lie in front of what surrounds them (an object in a bowl, a neighbour in front).
    let mut reach = vec![0usize; count];
    for i in 0..n {
        if s.patch[i] != 0 && !in_grown(i) {
            reach[s.patch[i] as usize - 1] += 1;
        }
    }
    let mut other_set = Vec::new();
    for k in 0..count {
        let total = inside[k] + outside[k];
        if set.contains(&k) || inside[k] == 0 || total < min_cells {
            continue;
        }
        if reach[k] * 10 >= total * 3 || in_front(g, s, k as u32 + 1) || refused.contains(&k) {
            other_set.push(k);
        }
    }
    let mut choice = Choice {
        target: vec![false; n],
        other: vec![false; n],
        target_patches: set.len(),
        other_patches: other_set.len(),
    };
    for i in 0..n {
        let p = s.patch[i];
        if p == 0 {
            continue;
        }
        let k = p as usize - 1;
        if set.contains(&k) {
            choice.target[i] = true;
        } else if other_set.contains(&k) {
            choice.other[i] = true;
        }
    }
    claim_creases(g, s, &mut choice);
    choice
}

/// How much nearer in colour a patch must be to a neighbour it touches than to the target
/// for it to be the neighbour's part (a handle in front, of the neighbour's colour).
const NEIGHBOUR_COLOUR: f64 = 0.5;

/// The mean colour of each patch's cells, and their count.
struct PatchColours {
    sum: Vec<[f64; 3]>,
    cells: Vec<usize>,
}

impl PatchColours {
    fn of(s: &Surfaces, at: &Layout<'_>, count: usize) -> Self {
        let mut out = Self {
            sum: vec![[0.0; 3]; count],
            cells: vec![0; count],
        };
        for (i, &p) in s.patch.iter().enumerate() {
            if p == 0 {
                continue;
            }
            let (k, c) = (p as usize - 1, at.colour[i]);
            for (a, b) in out.sum[k].iter_mut().zip(c) {
                *a += b;
            }
            out.cells[k] += 1;
        }
        out
    }

    fn mean(&self, set: &[usize]) -> Option<[f64; 3]> {
        let n: usize = set.iter().map(|&k| self.cells[k]).sum();
        (n > 0).then(|| {
            std::array::from_fn(|c| set.iter().map(|&k| self.sum[k][c]).sum::<f64>() / n as f64)
        })
    }

    /// Patch `k` is of neighbour `j`'s colour rather than of the target's (`set`): its mean
    /// colour lies at under [`NEIGHBOUR_COLOUR`] of its distance to the target's from `j`'s.
    /// Several colours per object stay possible: a second colour joins unless a touching
    /// neighbour has it.
    fn closer_to(&self, k: usize, j: usize, set: &[usize]) -> bool {
        let (Some(ck), Some(cj), Some(ct)) = (self.mean(&[k]), self.mean(&[j]), self.mean(set))
        else {
            return false;
        };
        let d = |a: [f64; 3], b: [f64; 3]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        d(ck, cj) < NEIGHBOUR_COLOUR * d(ck, ct)
    }
}

/// The patches with each one that the prompt box's core shares with cells outside the cut's
/// domain cut apart at its narrowest connection, where that connection is a bridge
/// ([`BRIDGE_SHARE`]): the box is a hard bound, so what reaches out of it through a few cells
/// is a neighbour that the crease bands did not quite separate. The cut is a minimum cut over
/// the patch's 4-connected cells between the core (the box's middle half) and the cells
/// outside the domain; the far side becomes a patch of its own.
fn split_at_bridges(g: &Grid<'_>, s: &Surfaces, at: &Layout<'_>, roi: &[f64; 4]) -> Surfaces {
    let n = g.w * g.h;
    let (qw, qh) = (0.25 * (roi[2] - roi[0]), 0.25 * (roi[3] - roi[1]));
    let core = |i: usize| {
        let (u, v) = (at.centre)(i);
        u >= roi[0] + qw && u <= roi[2] - qw && v >= roi[1] + qh && v <= roi[3] - qh
    };
    let mut out = s.clone();
    let neighbours = |i: usize| {
        let (x, y) = (i % g.w, i / g.w);
        [(x + 1 < g.w).then(|| i + 1), (y + 1 < g.h).then(|| i + g.w)]
    };
    // Each patch's cells, in one pass over the grid.
    let mut cells_of: Vec<Vec<usize>> = vec![Vec::new(); s.count()];
    for (i, &p) in s.patch.iter().enumerate() {
        if p != 0 {
            cells_of[p as usize - 1].push(i);
        }
    }
    // A cell's index within its patch's graph (u32::MAX outside the patch being cut); reset
    // after each patch.
    let mut local = vec![u32::MAX; n];
    for (patch, cells) in cells_of.iter().enumerate() {
        let (sources, sinks) = (
            cells.iter().filter(|&&i| core(i)).count(),
            cells.iter().filter(|&&i| !at.domain[i]).count(),
        );
        if sources < 4 || sinks < 4 {
            continue;
        }
        for (k, &i) in cells.iter().enumerate() {
            local[i] = k as u32;
        }
        let mut graph = crate::geometry::maxflow::Graph::new(cells.len(), 2 * cells.len());
        let mut crossing = 0usize;
        for (k, &i) in cells.iter().enumerate() {
            if core(i) {
                graph.add_terminal(k, f64::INFINITY, 0.0);
            } else if !at.domain[i] {
                graph.add_terminal(k, 0.0, f64::INFINITY);
            }
            for j in neighbours(i).into_iter().flatten() {
                if local[j] == u32::MAX {
                    continue;
                }
                graph.add_edge(k, local[j] as usize, 1.0, 1.0);
                if at.domain[i] != at.domain[j] {
                    crossing += 1;
                }
            }
        }
        for &i in cells {
            local[i] = u32::MAX;
        }
        let bridge = graph.maxflow();
        if bridge > BRIDGE_SHARE * crossing as f64 {
            continue;
        }
        let new_id = out.sizes.len() as u32 + 1;
        let mut moved = 0;
        for (k, &i) in cells.iter().enumerate() {
            if !graph.is_source_side(k) {
                out.patch[i] = new_id;
                moved += 1;
            }
        }
        out.sizes[patch] -= moved;
        out.sizes.push(moved);
    }
    out
}

/// Crease bands belong to whichever patch is nearest: a band reached first from another
/// object's patch is that object's (the inside of a neighbouring bowl, all creases, is the
/// bowl's), one reached first from the target stays for colour to decide.
fn claim_creases(g: &Grid<'_>, s: &Surfaces, choice: &mut Choice) {
    let n = g.w * g.h;
    // 0: unclaimed, 1: the target's side, 2: another object's.
    let mut owner = vec![0u8; n];
    let mut queue = std::collections::VecDeque::new();
    for (i, o) in owner.iter_mut().enumerate() {
        if choice.target[i] {
            *o = 1;
            queue.push_back(i);
        } else if choice.other[i] {
            *o = 2;
            queue.push_back(i);
        }
    }
    // Where a band lies between the target and another object, each of its cells goes to the
    // side its surface rises toward (the valley where two objects meet is the band's deepest
    // line); the rest are claimed from the nearest side.
    for i in 0..n {
        if s.crease[i] {
            if let Some(side) = across_the_valley(g, s, &owner, i) {
                owner[i] = side;
            }
        }
    }
    for (i, o) in owner.iter().enumerate() {
        if s.crease[i] && *o != 0 {
            queue.push_back(i);
        }
    }
    while let Some(i) = queue.pop_front() {
        let (x, y) = ((i % g.w) as i64, (i / g.w) as i64);
        for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= g.w as i64 || ny >= g.h as i64 {
                continue;
            }
            let j = ny as usize * g.w + nx as usize;
            if owner[j] == 0 && s.crease[j] {
                owner[j] = owner[i];
                queue.push_back(j);
            }
        }
    }
    for ((other, crease), o) in choice.other.iter_mut().zip(&s.crease).zip(&owner) {
        if *crease && *o == 2 {
            *other = true;
        }
    }
}

/// The owner (1: target, 2: another object) of crease cell `i` when the band it lies in
/// separates the target from another object: along the direction across the band whose two
/// ends are patches of different owners (the shortest such crossing), the cell belongs to the
/// side whose neighbouring cell is nearer the camera.
fn across_the_valley(g: &Grid<'_>, s: &Surfaces, owner: &[u8], i: usize) -> Option<u8> {
    let p = g.point[i]?;
    let reach = 3 * g.stride(p.z) + 3;
    let (x, y) = ((i % g.w) as i64, (i / g.w) as i64);
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && x < g.w as i64 && y < g.h as i64;
    let end = |dx: i64, dy: i64| -> Option<(i64, u8)> {
        (1..=reach).find_map(|r| {
            let (nx, ny) = (x + dx * r, y + dy * r);
            if !inside(nx, ny) {
                return Some(None);
            }
            let j = ny as usize * g.w + nx as usize;
            if s.crease[j] {
                return None;
            }
            Some((s.patch[j] != 0 && owner[j] != 0).then_some((r, owner[j])))
        })?
    };
    let mut best: Option<(i64, u8)> = None;
    for (dx, dy) in [(1i64, 0i64), (0, 1), (1, 1), (1, -1)] {
        let (Some((ra, oa)), Some((rb, ob))) = (end(dx, dy), end(-dx, -dy)) else {
            continue;
        };
        if oa == ob || best.is_some_and(|(span, _)| span <= ra + rb) {
            continue;
        }
        let z = |dx: i64, dy: i64| {
            inside(x + dx, y + dy)
                .then(|| g.point[(y + dy) as usize * g.w + (x + dx) as usize])
                .flatten()
                .map(|q| q.z)
        };
        let (Some(za), Some(zb)) = (z(dx, dy), z(-dx, -dy)) else {
            continue;
        };
        best = Some((ra + rb, if za < zb { oa } else { ob }));
    }
    best.map(|(_, side)| side)
}

/// Whether patch `id` meets one of the patches of `set` at continuous depth (across at most
/// a crease band), or lies behind it where they meet (a bowl's inside seen past its rim):
/// parts of one object meet so; a neighbour in front of the target meets it at a step
/// toward the camera.
fn touches(g: &Grid<'_>, s: &Surfaces, set: &[usize], id: u32) -> bool {
    let mut contacts = 0;
    for y in 0..g.h as i64 {
        for x in 0..g.w as i64 {
            let i = y as usize * g.w + x as usize;
            if s.patch[i] != id {
                continue;
            }
            let Some(p) = g.point[i] else { continue };
            let k = g.stride(p.z);
            let hit = (1..=3 * k + 3).step_by((k as usize / 2).max(1)).any(|r| {
                [
                    (1i64, 0i64),
                    (-1, 0),
                    (0, 1),
                    (0, -1),
                    (1, 1),
                    (1, -1),
                    (-1, 1),
                    (-1, -1),
                ]
                .iter()
                .any(|(dx, dy)| {
                    let (nx, ny) = (x + dx * r, y + dy * r);
                    if nx < 0 || ny < 0 || nx >= g.w as i64 || ny >= g.h as i64 {
                        return false;
                    }
                    let j = ny as usize * g.w + nx as usize;
                    let pj = s.patch[j];
                    pj != 0
                        && set.contains(&(pj as usize - 1))
                        && g.point[j].is_some_and(|q| q.z - p.z < 0.02 + 0.02 * p.z)
                })
            });
            if hit {
                contacts += 1;
                if contacts >= 3 {
                    return true;
                }
            }
        }
    }
    false
}

/// Whether patch `id` lies in front of what surrounds it: its cells near its border are
/// nearer the camera than the ring of cells around it, by more than a centimetre (an object
/// lying in a bowl occludes the bowl behind it; a cavity's floor lies behind its rim).
fn in_front(g: &Grid<'_>, s: &Surfaces, id: u32) -> bool {
    let (mut edge, mut ring) = (Vec::new(), Vec::new());
    for y in 0..g.h as i64 {
        for x in 0..g.w as i64 {
            let i = y as usize * g.w + x as usize;
            let Some(p) = g.point[i] else { continue };
            let r = 2 * g.stride(p.z) + 3;
            let mine = s.patch[i] == id;
            // Distance to the patch's border, capped at r.
            let mut near_other = false;
            let mut near_mine = false;
            for dy in [-r, 0, r] {
                for dx in [-r, 0, r] {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= g.w as i64 || ny >= g.h as i64 {
                        continue;
                    }
                    let j = ny as usize * g.w + nx as usize;
                    if s.patch[j] == id {
                        near_mine = true;
                    } else {
                        near_other = true;
                    }
                }
            }
            if mine && near_other {
                edge.push(p.z);
            } else if !mine && near_mine {
                ring.push(p.z);
            }
        }
    }
    if edge.len() < 4 || ring.len() < 4 {
        return false;
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (e, r) = (med(&mut edge), med(&mut ring));
    r - e > 0.01_f64.max(0.015 * e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a height field z(x, y) (metres, camera looking straight along +z), one per
    /// cell 2 mm apart, with the camera 0.6 m away.
    fn field(
        w: usize,
        h: usize,
        depth: impl Fn(f64, f64) -> Option<f64>,
    ) -> Vec<Option<Vector3<f64>>> {
        let mut pts = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (
                    (x as f64 - w as f64 / 2.0) * 0.002,
                    (y as f64 - h as f64 / 2.0) * 0.002,
                );
                pts.push(depth(px, py).map(|z| Vector3::new(px * z / 0.6, py * z / 0.6, z)));
            }
        }
        pts
    }

    #[test]
    fn two_cylinders_side_by_side_are_two_patches_and_one_cylinder_is_one() {
        // Two cylinders of 3 cm radius whose axes run along y, touching at x = 0: their
        // fronts bulge toward the camera, and where they meet is a concave valley.
        let r = 0.03;
        let two = field(80, 40, |x, _| {
            let c = if x < 0.0 { -r } else { r };
            let dx = x - c;
            (dx.abs() < r).then(|| 0.6 - (r * r - dx * dx).sqrt())
        });
        let g = Grid {
            w: 80,
            h: 40,
            point: &two,
            cell_per_m: 0.002 / 0.6,
        };
        let s = patches(&g, &vec![true; 80 * 40]);
        let big: Vec<usize> = s.sizes.iter().copied().filter(|n| *n > 200).collect();
        assert_eq!(big.len(), 2, "{:?}", s.sizes);
        // One cylinder alone bulges everywhere: convex, one patch.
        let one = field(60, 40, |x, _| {
            (x.abs() < 0.058).then(|| 0.6 - (0.06f64.powi(2) - x * x).sqrt())
        });
        let g = Grid {
            w: 60,
            h: 40,
            point: &one,
            cell_per_m: 0.002 / 0.6,
        };
        let s = patches(&g, &vec![true; 60 * 40]);
        let big: Vec<usize> = s.sizes.iter().copied().filter(|n| *n > 200).collect();
        assert_eq!(big.len(), 1, "{:?}", s.sizes);
        assert!(!s.crease.iter().any(|c| *c));
    }

    #[test]
    fn a_bowl_inside_is_smooth_but_a_step_into_it_is_a_crease() {
        // A spherical cavity of 8 cm radius seen from its open side: concave, but gently.
        let bowl = field(60, 60, |x, y| {
            let r2 = x * x + y * y;
            (r2 < 0.05f64.powi(2)).then(|| 0.6 + (0.08f64.powi(2) - r2).sqrt() - 0.08)
        });
        let g = Grid {
            w: 60,
            h: 60,
            point: &bowl,
            cell_per_m: 0.002 / 0.6,
        };
        let s = patches(&g, &vec![true; 60 * 60]);
        assert!(
            s.crease.iter().filter(|c| **c).count() < 20,
            "{}",
            s.crease.iter().filter(|c| **c).count()
        );
        // A right-angled inside corner: a floor and a wall.
        let corner = field(60, 40, |x, _| Some(if x < 0.0 { 0.62 + x } else { 0.62 }));
        let g = Grid {
            w: 60,
            h: 40,
            point: &corner,
            cell_per_m: 0.002 / 0.6,
        };
        let s = patches(&g, &vec![true; 60 * 40]);
        assert!(s.crease.iter().any(|c| *c));
        assert!(concave(
            &Vector3::new(-0.01, 0.0, 0.61),
            &Vector3::new(0.707, 0.0, -0.707),
            &Vector3::new(0.01, 0.0, 0.62),
            &Vector3::new(0.0, 0.0, -1.0),
        ));
    }
}
