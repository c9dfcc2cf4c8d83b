//! Which tiles to keep in memory around the robot.

/// Which tiles to keep in memory: those within `radius` tiles (along x and
/// along y) of the robot's, as it moves.
#[derive(Debug, Clone)]
pub struct NearTiles {
    radius: usize,
    tiles: [usize; 2],
    kept: Vec<bool>,
    centre: Option<[usize; 2]>,
}

impl NearTiles {
    /// For a map of `tiles` tiles, keeping a (2 · radius + 1)² square.
    pub fn new(tiles: [usize; 2], radius: usize) -> Self {
        Self {
            radius,
            tiles,
            kept: vec![false; tiles[0] * tiles[1]],
            centre: None,
        }
    }

    /// The robot is now over tile `centre`: the tiles to bring in and the
    /// tiles to let go (indices y · tiles_x + x), each once.
    pub fn move_to(&mut self, centre: [usize; 2]) -> (Vec<usize>, Vec<usize>) {
        if self.centre == Some(centre) {
            return (Vec::new(), Vec::new());
        }
        self.centre = Some(centre);
        let [tx, ty] = self.tiles;
        let near = |t: usize| {
            let (x, y) = (t % tx, t / tx);
            x.abs_diff(centre[0]) <= self.radius && y.abs_diff(centre[1]) <= self.radius
        };
        let (mut load, mut release) = (Vec::new(), Vec::new());
        let (x0, x1) = (
            centre[0].saturating_sub(self.radius),
            (centre[0] + self.radius).min(tx.saturating_sub(1)),
        );
        let (y0, y1) = (
            centre[1].saturating_sub(self.radius),
            (centre[1] + self.radius).min(ty.saturating_sub(1)),
        );
        for (t, kept) in self.kept.iter_mut().enumerate() {
            if *kept && !near(t) {
                *kept = false;
                release.push(t);
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let t = y * tx + x;
                if !self.kept[t] {
                    self.kept[t] = true;
                    load.push(t);
                }
            }
        }
        (load, release)
    }

    /// Tiles kept now.
    pub fn kept(&self) -> usize {
        self.kept.iter().filter(|&&k| k).count()
    }
}
