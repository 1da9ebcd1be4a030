//! Line and token reading for the text formats (OBJ, OFF, ASCII PLY's size bound). In: a
//! `BufRead` of the file's bytes. Out: numbered lines, whitespace-separated tokens up to a `#`
//! comment, and numbers parsed from tokens, with error kinds that name the line.

use std::io::BufRead;

use super::{data_err, read_err, Kind};

/// Fewest bytes of any text record line: one token and a newline. Valid vertex and face lines
/// are longer, but a bound that holds for broken lines too lets them report their real error.
pub(super) const MIN_LINE_BYTES: u64 = 2;

/// Line reader over bytes: counts lines and bytes consumed.
pub(super) struct Lines<R> {
    r: R,
    buf: Vec<u8>,
    line: u64,
    pub(super) consumed: u64,
}

impl<R: BufRead> Lines<R> {
    pub(super) fn new(r: R) -> Self {
        Self {
            r,
            buf: Vec::with_capacity(256),
            line: 0,
            consumed: 0,
        }
    }

    /// The next line with its 1-based number, or `None` at the end.
    pub(super) fn next(&mut self) -> Result<Option<(u64, &[u8])>, Kind> {
        self.buf.clear();
        let n = self.r.read_until(b'\n', &mut self.buf).map_err(read_err)?;
        if n == 0 {
            return Ok(None);
        }
        self.line += 1;
        self.consumed += n as u64;
        Ok(Some((self.line, &self.buf)))
    }

    /// The next line that holds a token, skipping blank and comment-only lines.
    pub(super) fn next_content(&mut self) -> Result<Option<(u64, &[u8])>, Kind> {
        loop {
            // Decided first and borrowed again after, so that `self.buf` is free for the next
            // iteration.
            let blank = match self.next()? {
                None => return Ok(None),
                Some((_, text)) => tokens(text).next().is_none(),
            };
            if !blank {
                return Ok(Some((self.line, &self.buf)));
            }
        }
    }
}

/// Whitespace-separated tokens of a line, up to a `#` comment. One pass, no allocation: this
/// loop is most of the time of reading a large OBJ or OFF file.
pub(super) struct Tokens<'a> {
    s: &'a [u8],
    i: usize,
}

pub(super) fn tokens(text: &[u8]) -> Tokens<'_> {
    Tokens { s: text, i: 0 }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a [u8];

    fn next(&mut self) -> Option<&'a [u8]> {
        let s = self.s;
        let mut i = self.i;
        while i < s.len() && s[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= s.len() || s[i] == b'#' {
            self.i = s.len();
            return None;
        }
        let start = i;
        while i < s.len() && !s[i].is_ascii_whitespace() && s[i] != b'#' {
            i += 1;
        }
        self.i = i;
        Some(&s[start..i])
    }
}

pub(super) fn parse_f64(tok: &[u8]) -> Option<f64> {
    std::str::from_utf8(tok).ok()?.parse().ok()
}

pub(super) fn parse_i64(tok: &[u8]) -> Option<i64> {
    let (neg, digits) = match tok.split_first()? {
        (b'-', rest) => (true, rest),
        (b'+', rest) => (false, rest),
        _ => (false, tok),
    };
    if digits.is_empty() {
        return None;
    }
    let mut v: i64 = 0;
    for &d in digits {
        if !d.is_ascii_digit() {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(i64::from(d - b'0'))?;
    }
    Some(if neg { -v } else { v })
}

pub(super) fn parse_u64(tok: &[u8]) -> Option<u64> {
    u64::try_from(parse_i64(tok)?).ok()
}

/// A token quoted for an error message, cut to a readable length.
pub(super) fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(&tok[..tok.len().min(40)]);
    format!("{s:?}")
}

pub(super) fn parse_point<'a>(
    toks: &mut impl Iterator<Item = &'a [u8]>,
    line: u64,
) -> Result<[f64; 3], Kind> {
    let mut p = [0.0; 3];
    for c in &mut p {
        let t = toks
            .next()
            .ok_or_else(|| data_err(line, "a vertex needs 3 coordinates"))?;
        *c = parse_f64(t).ok_or_else(|| data_err(line, format!("bad coordinate {}", show(t))))?;
    }
    Ok(p)
}
