//! Reader of the Siconos LCP test-set `.dat` format.

use nalgebra::{DMatrix, DVector};

/// Largest LCP read from a file: M (n²) and Lemke's tableau (2n² + 2n)
/// take 24·n² bytes, 384 MB at n = 4000 (the Siconos test set has n <= 40).
pub const LCP_MAX_DIM: usize = 4000;
/// Largest LCP file read: a dense n = 4000 problem in full precision.
pub const LCP_FILE_MAX_BYTES: u64 = 512 << 20;

/// Parses an LCP in the Siconos test-set format (see
/// shared/reference/siconos/README.md): n; storage (0 dense, 1 sparse
/// block); the matrix; q (n numbers); any trailing text is a comment.
/// Dense storage: `rows`, `cols`, `rows cols`, then n·n numbers in
/// COLUMN-major order. Sparse-block storage: the block layout (number of
/// blocks, block rows/cols, cumulative block sizes, row pointers, column
/// indices), then each block as its index and its entries column-major.
///
/// Nothing is allocated before n is checked against the file: q alone needs
/// n numbers and dense storage n² more, so n is bounded by the number of
/// tokens actually present, and by [`LCP_MAX_DIM`].
pub fn parse_siconos_lcp(text: &str) -> Result<(DMatrix<f64>, DVector<f64>), String> {
    let total = text.split_whitespace().count();
    let mut tok = Tokens { it: text.split_whitespace(), count: 0 };
    let n = tok.usize("problem size n")?;
    if n == 0 {
        return Err("problem size n must be positive".into());
    }
    if n > LCP_MAX_DIM {
        return Err(format!("problem size n = {} exceeds the supported maximum of {}", n, LCP_MAX_DIM));
    }
    let storage = tok.usize("storage type")?;
    let rows = tok.usize("matrix rows")?;
    let cols = tok.usize("matrix columns")?;
    if rows != n || cols != n {
        return Err(format!("matrix is {}x{}, but the problem size is {}", rows, cols, n));
    }
    if storage > 1 {
        return Err(format!("storage type {} is not supported (0 dense, 1 sparse block)", storage));
    }
    // Header tokens: n, storage, rows, cols (+ rows, cols for dense).
    if total < 4 + n {
        return Err(format!(
            "unexpected end of file: the header says n = {}, but the file has only {} numbers in all (q alone needs {})",
            n, total, n
        ));
    }
    if storage == 0 && total < 6 + n * n + n {
        return Err(format!(
            "unexpected end of file: the header says n = {} in dense storage, which needs {} numbers after the header, but the file has only {}",
            n,
            n * n + n,
            total.saturating_sub(6)
        ));
    }
    let mut m = DMatrix::zeros(n, n);
    match storage {
        0 => {
            let (r2, c2) = (tok.usize("matrix rows (repeated)")?, tok.usize("matrix columns (repeated)")?);
            if r2 != n || c2 != n {
                return Err(format!("dense block header says {}x{}, expected {}x{}", r2, c2, n, n));
            }
            for j in 0..n {
                for i in 0..n {
                    m[(i, j)] = tok.f64("matrix entry")?;
                }
            }
        }
        1 => parse_sparse_block(&mut tok, &mut m)?,
        s => return Err(format!("storage type {} is not supported (0 dense, 1 sparse block)", s)),
    }
    let mut q = DVector::zeros(n);
    for i in 0..n {
        q[i] = tok.f64("vector q entry")?;
    }
    Ok((m, q))
}

fn parse_sparse_block(tok: &mut Tokens<'_>, m: &mut DMatrix<f64>) -> Result<(), String> {
    let n = m.nrows();
    let nblocks = tok.usize("number of blocks")?;
    if nblocks == 0 {
        return Ok(());
    }
    let br = tok.usize("number of block rows")?;
    let bc = tok.usize("number of block columns")?;
    if br == 0 || bc == 0 || br > n || bc > n {
        return Err(format!("block grid {}x{} does not fit a {}x{} matrix", br, bc, n, n));
    }
    let mut row_end = Vec::with_capacity(br);
    for _ in 0..br {
        row_end.push(tok.usize("cumulative block row size")?);
    }
    let mut col_end = Vec::with_capacity(bc);
    for _ in 0..bc {
        col_end.push(tok.usize("cumulative block column size")?);
    }
    for (name, ends) in [("row", &row_end), ("column", &col_end)] {
        if ends.windows(2).any(|p| p[1] <= p[0]) || ends[0] == 0 || *ends.last().unwrap() != n {
            return Err(format!("cumulative block {} sizes {:?} must increase strictly to {}", name, ends, n));
        }
    }
    let filled1 = tok.usize("row pointer count")?;
    let filled2 = tok.usize("column index count")?;
    if filled1 != br + 1 || filled2 != nblocks {
        return Err(format!(
            "row pointer count {} / column index count {} do not match {} block rows / {} blocks",
            filled1, filled2, br, nblocks
        ));
    }
    let mut row_ptr = Vec::with_capacity(filled1);
    for _ in 0..filled1 {
        row_ptr.push(tok.usize("block row pointer")?);
    }
    if row_ptr[0] != 0 || row_ptr.windows(2).any(|p| p[1] < p[0]) || row_ptr[br] != nblocks {
        return Err(format!("block row pointers {:?} must rise from 0 to {}", row_ptr, nblocks));
    }
    let mut col_idx = Vec::with_capacity(filled2);
    for _ in 0..filled2 {
        let c = tok.usize("block column index")?;
        if c >= bc {
            return Err(format!("block column index {} out of range (0..{})", c, bc));
        }
        col_idx.push(c);
    }
    for ib in 0..br {
        let r0 = if ib == 0 { 0 } else { row_end[ib - 1] };
        for (k, &jb) in col_idx.iter().enumerate().take(row_ptr[ib + 1]).skip(row_ptr[ib]) {
            let c0 = if jb == 0 { 0 } else { col_end[jb - 1] };
            let id = tok.usize("block number")?;
            if id != k {
                return Err(format!("block number {} found where block {} was expected", id, k));
            }
            for j in c0..col_end[jb] {
                for i in r0..row_end[ib] {
                    m[(i, j)] = tok.f64("block entry")?;
                }
            }
        }
    }
    Ok(())
}

struct Tokens<'a> {
    it: std::str::SplitWhitespace<'a>,
    count: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, what: &str) -> Result<&'a str, String> {
        self.count += 1;
        self.it
            .next()
            .ok_or_else(|| format!("unexpected end of file: expected {} (token {})", what, self.count))
    }
    fn usize(&mut self, what: &str) -> Result<usize, String> {
        let t = self.next(what)?;
        t.parse::<usize>()
            .map_err(|_| format!("expected {} (a non-negative integer) at token {}, found {:?}", what, self.count, t))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        let t = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("expected {} (a finite number) at token {}, found {:?}", what, self.count, t)),
        }
    }
}
