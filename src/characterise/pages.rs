//! A Parquet page reader for ZSTD column chunks that reuses one decompression context per
//! thread.
//!
//! parquet-rs creates a ZSTD decompression context for every column chunk it reads, and
//! creating one executes `cpuid` twice (zstd's BMI2 detection). Under a hypervisor that
//! traps `cpuid` this costs about 14 µs per chunk, a quarter of the time the
//! `characterise` command spends on a trace of one-simulation row groups (measured with
//! `perf` on the 2-core VM of `docs/characterise.md`). This reader takes the chunk's bytes,
//! splits them into pages with a small Thrift compact-protocol parser of the page headers,
//! decompresses each page with the thread's context and hands the uncompressed pages to
//! parquet's own column readers, which do all the value and level decoding.
//!
//! Only what a page header says is read; statistics and CRCs are skipped. Any other codec
//! goes through parquet's own page reader.

use std::cell::RefCell;

use parquet::basic::Encoding;
use parquet::column::page::{Page, PageMetadata, PageReader};
use parquet::errors::{ParquetError, Result};

thread_local! {
    static DCTX: RefCell<Option<zstd::bulk::Decompressor<'static>>> = const { RefCell::new(None) };
}

fn err(what: impl Into<String>) -> ParquetError {
    ParquetError::General(what.into())
}

/// Decompresses one ZSTD frame of `size` bytes with this thread's context.
fn decompress(body: &[u8], size: usize) -> Result<Vec<u8>> {
    DCTX.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(
                zstd::bulk::Decompressor::new()
                    .map_err(|e| err(format!("cannot create a zstd context: {e}")))?,
            );
        }
        let d = slot.as_mut().expect("context created");
        let out = d
            .decompress(body, size)
            .map_err(|e| err(format!("zstd: {e}")))?;
        if out.len() != size {
            return Err(err(format!(
                "page decompressed to {} bytes, its header says {size}",
                out.len()
            )));
        }
        Ok(out)
    })
}

// ---------------------------------------------------------------------------------------
// Thrift compact protocol (only what page headers need)

struct Thrift<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Thrift<'a> {
    fn byte(&mut self) -> Result<u8> {
        let v = *self
            .b
            .get(self.pos)
            .ok_or_else(|| err("page header runs past the column chunk"))?;
        self.pos += 1;
        Ok(v)
    }

    fn varint(&mut self) -> Result<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            v |= ((b & 0x7f) as u64) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(err("page header: varint too long"))
    }

    fn zigzag(&mut self) -> Result<i64> {
        let v = self.varint()?;
        Ok((v >> 1) as i64 ^ -((v & 1) as i64))
    }

    fn i32(&mut self) -> Result<i32> {
        i32::try_from(self.zigzag()?).map_err(|_| err("page header: i32 out of range"))
    }

    fn skip_bytes(&mut self, n: usize) -> Result<()> {
        if n > self.b.len() - self.pos {
            return Err(err("page header runs past the column chunk"));
        }
        self.pos += n;
        Ok(())
    }

    /// Refuses a collection of `n` elements that cannot fit in the bytes left (each element
    /// takes at least one byte), before skipping element by element.
    fn check_count(&self, n: u64) -> Result<()> {
        if n > (self.b.len() - self.pos) as u64 {
            return Err(err(format!(
                "page header: a collection of {n} elements runs past the column chunk"
            )));
        }
        Ok(())
    }

    /// Skips an element of a list, set or map: a boolean takes a byte there (unlike a
    /// boolean field, whose value is in its field header).
    fn skip_element(&mut self, t: u8, depth: u32) -> Result<()> {
        if t == 1 || t == 2 {
            self.skip_bytes(1)
        } else {
            self.skip(t, depth)
        }
    }

    /// Skips a value of compact type `t` (`depth` guards against hostile nesting).
    fn skip(&mut self, t: u8, depth: u32) -> Result<()> {
        if depth > 32 {
            return Err(err("page header nests too deeply"));
        }
        match t {
            1 | 2 => Ok(()),
            3 => self.skip_bytes(1),
            4..=6 => self.varint().map(drop),
            7 => self.skip_bytes(8),
            8 => {
                let n = self.varint()? as usize;
                self.skip_bytes(n)
            }
            9 | 10 => {
                let h = self.byte()?;
                let n = match h >> 4 {
                    15 => self.varint()?,
                    n => n as u64,
                };
                self.check_count(n)?;
                let et = h & 0x0f;
                for _ in 0..n {
                    self.skip_element(et, depth + 1)?;
                }
                Ok(())
            }
            11 => {
                let n = self.varint()?;
                self.check_count(n)?;
                if n > 0 {
                    let kv = self.byte()?;
                    for _ in 0..n {
                        self.skip_element(kv >> 4, depth + 1)?;
                        self.skip_element(kv & 0x0f, depth + 1)?;
                    }
                }
                Ok(())
            }
            12 => self.strukt(depth + 1, |_, _, _| Ok(false)),
            _ => Err(err(format!("page header: unknown thrift type {t}"))),
        }
    }

    /// Reads a struct; `field(self, id, type)` reads the fields it knows (returning true)
    /// and the rest are skipped. Booleans are passed as types 1 (true) and 2 (false).
    fn strukt(
        &mut self,
        depth: u32,
        mut field: impl FnMut(&mut Self, i16, u8) -> Result<bool>,
    ) -> Result<()> {
        let mut id: i16 = 0;
        loop {
            let h = self.byte()?;
            if h == 0 {
                return Ok(());
            }
            let t = h & 0x0f;
            id = match h >> 4 {
                0 => i16::try_from(self.zigzag()?).map_err(|_| err("page header: field id"))?,
                d => id.wrapping_add(d as i16),
            };
            if !field(self, id, t)? {
                self.skip(t, depth)?;
            }
        }
    }
}

fn encoding(code: i32) -> Result<Encoding> {
    #[allow(deprecated)]
    Ok(match code {
        0 => Encoding::PLAIN,
        2 => Encoding::PLAIN_DICTIONARY,
        3 => Encoding::RLE,
        4 => Encoding::BIT_PACKED,
        5 => Encoding::DELTA_BINARY_PACKED,
        6 => Encoding::DELTA_LENGTH_BYTE_ARRAY,
        7 => Encoding::DELTA_BYTE_ARRAY,
        8 => Encoding::RLE_DICTIONARY,
        9 => Encoding::BYTE_STREAM_SPLIT,
        10 => Encoding::ALP,
        other => return Err(err(format!("page header: unknown encoding {other}"))),
    })
}

/// The parts of a page header a reader needs.
#[derive(Debug, Default)]
struct Header {
    kind: i32,
    uncompressed: i32,
    compressed: i32,
    num_values: i32,
    encoding: i32,
    def_encoding: i32,
    rep_encoding: i32,
    is_sorted: bool,
    num_nulls: i32,
    num_rows: i32,
    def_len: i32,
    rep_len: i32,
    is_compressed: bool,
}

const DATA_PAGE: i32 = 0;
const INDEX_PAGE: i32 = 1;
const DICTIONARY_PAGE: i32 = 2;
const DATA_PAGE_V2: i32 = 3;

fn parse_header(b: &[u8]) -> Result<(Header, usize)> {
    let mut p = Thrift { b, pos: 0 };
    let mut h = Header {
        is_compressed: true,
        ..Default::default()
    };
    p.strukt(0, |p, id, t| {
        Ok(match (id, t) {
            (1, 5) => {
                h.kind = p.i32()?;
                true
            }
            (2, 5) => {
                h.uncompressed = p.i32()?;
                true
            }
            (3, 5) => {
                h.compressed = p.i32()?;
                true
            }
            (5, 12) => {
                p.strukt(1, |p, id, t| {
                    Ok(match (id, t) {
                        (1, 5) => {
                            h.num_values = p.i32()?;
                            true
                        }
                        (2, 5) => {
                            h.encoding = p.i32()?;
                            true
                        }
                        (3, 5) => {
                            h.def_encoding = p.i32()?;
                            true
                        }
                        (4, 5) => {
                            h.rep_encoding = p.i32()?;
                            true
                        }
                        _ => false,
                    })
                })?;
                true
            }
            (7, 12) => {
                p.strukt(1, |p, id, t| {
                    Ok(match (id, t) {
                        (1, 5) => {
                            h.num_values = p.i32()?;
                            true
                        }
                        (2, 5) => {
                            h.encoding = p.i32()?;
                            true
                        }
                        (3, 1 | 2) => {
                            h.is_sorted = t == 1;
                            true
                        }
                        _ => false,
                    })
                })?;
                true
            }
            (8, 12) => {
                p.strukt(1, |p, id, t| {
                    Ok(match (id, t) {
                        (1, 5) => {
                            h.num_values = p.i32()?;
                            true
                        }
                        (2, 5) => {
                            h.num_nulls = p.i32()?;
                            true
                        }
                        (3, 5) => {
                            h.num_rows = p.i32()?;
                            true
                        }
                        (4, 5) => {
                            h.encoding = p.i32()?;
                            true
                        }
                        (5, 5) => {
                            h.def_len = p.i32()?;
                            true
                        }
                        (6, 5) => {
                            h.rep_len = p.i32()?;
                            true
                        }
                        (7, 1 | 2) => {
                            h.is_compressed = t == 1;
                            true
                        }
                        _ => false,
                    })
                })?;
                true
            }
            _ => false,
        })
    })?;
    Ok((h, p.pos))
}

fn count(v: i32, what: &str) -> Result<u32> {
    u32::try_from(v).map_err(|_| err(format!("page header: negative {what} {v}")))
}

/// The pages of one ZSTD column chunk, held in memory.
pub struct ZstdPages {
    data: Vec<u8>,
    pos: usize,
    max_page: usize,
}

impl ZstdPages {
    /// The pages of the column chunk whose bytes are `data`; a page header claiming more
    /// than `max_page` uncompressed bytes is refused (rather than allocated).
    pub fn new(data: Vec<u8>, max_page: usize) -> Self {
        ZstdPages {
            data,
            pos: 0,
            max_page,
        }
    }

    fn next_page(&mut self) -> Result<Option<Page>> {
        while self.pos < self.data.len() {
            let (h, hlen) = parse_header(&self.data[self.pos..])?;
            let compressed = count(h.compressed, "compressed size")? as usize;
            let uncompressed = count(h.uncompressed, "uncompressed size")? as usize;
            if uncompressed > self.max_page {
                return Err(err(format!(
                    "page header claims {uncompressed} uncompressed bytes, more than the \
                     {} its column chunk can hold",
                    self.max_page
                )));
            }
            let start = self.pos + hlen;
            let end = start
                .checked_add(compressed)
                .filter(|&e| e <= self.data.len())
                .ok_or_else(|| err("page runs past the column chunk"))?;
            self.pos = end;
            let body = &self.data[start..end];
            let page = match h.kind {
                DATA_PAGE => Page::DataPage {
                    buf: decompress(body, uncompressed)?.into(),
                    num_values: count(h.num_values, "value count")?,
                    encoding: encoding(h.encoding)?,
                    def_level_encoding: encoding(h.def_encoding)?,
                    rep_level_encoding: encoding(h.rep_encoding)?,
                    statistics: None,
                },
                DICTIONARY_PAGE => Page::DictionaryPage {
                    buf: decompress(body, uncompressed)?.into(),
                    num_values: count(h.num_values, "value count")?,
                    encoding: encoding(h.encoding)?,
                    is_sorted: h.is_sorted,
                },
                DATA_PAGE_V2 => {
                    let levels = count(h.def_len, "level length")? as usize
                        + count(h.rep_len, "level length")? as usize;
                    if levels > body.len() || levels > uncompressed {
                        return Err(err("page levels run past the page"));
                    }
                    let mut buf = body[..levels].to_vec();
                    if h.is_compressed {
                        buf.extend(decompress(&body[levels..], uncompressed - levels)?);
                    } else {
                        buf.extend_from_slice(&body[levels..]);
                    }
                    Page::DataPageV2 {
                        buf: buf.into(),
                        num_values: count(h.num_values, "value count")?,
                        encoding: encoding(h.encoding)?,
                        num_nulls: count(h.num_nulls, "null count")?,
                        num_rows: count(h.num_rows, "row count")?,
                        def_levels_byte_len: count(h.def_len, "level length")?,
                        rep_levels_byte_len: count(h.rep_len, "level length")?,
                        is_compressed: false,
                        statistics: None,
                    }
                }
                INDEX_PAGE => continue,
                other => return Err(err(format!("unknown page type {other}"))),
            };
            return Ok(Some(page));
        }
        Ok(None)
    }
}

impl Iterator for ZstdPages {
    type Item = Result<Page>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_page().transpose()
    }
}

impl PageReader for ZstdPages {
    fn get_next_page(&mut self) -> Result<Option<Page>> {
        self.next_page()
    }

    fn peek_next_page(&mut self) -> Result<Option<PageMetadata>> {
        Err(err(
            "ZstdPages reads whole column chunks; peeking is not supported",
        ))
    }

    fn skip_next_page(&mut self) -> Result<()> {
        Err(err(
            "ZstdPages reads whole column chunks; skipping is not supported",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thrift_varints_and_skips() {
        // zigzag: 0 → 0, -1 → 1, 1 → 2, 300 → 600 (0xd8 0x04)
        let mut p = Thrift {
            b: &[0x00, 0x01, 0x02, 0xd8, 0x04],
            pos: 0,
        };
        assert_eq!(p.zigzag().unwrap(), 0);
        assert_eq!(p.zigzag().unwrap(), -1);
        assert_eq!(p.zigzag().unwrap(), 1);
        assert_eq!(p.zigzag().unwrap(), 300);
        assert!(p.byte().is_err(), "reads past the end are errors");
        // A struct {1: i32 = 5, 2: binary "ab", 4: list<i32> [1, 2], 5: struct {}} then STOP.
        let b = [
            0x15, 0x05, 0x18, 0x02, b'a', b'b', 0x29, 0x25, 0x02, 0x04, 0x1c, 0x00, 0x00,
        ];
        let mut p = Thrift { b: &b, pos: 0 };
        let mut seen = Vec::new();
        p.strukt(0, |p, id, t| {
            seen.push((id, t));
            Ok(if id == 1 {
                assert_eq!(p.i32()?, -3);
                true
            } else {
                false
            })
        })
        .unwrap();
        assert_eq!(seen, vec![(1, 5), (2, 8), (4, 9), (5, 12)]);
        assert_eq!(p.pos, b.len());
        let mut truncated = Thrift { b: &b[..5], pos: 0 };
        assert!(truncated.strukt(0, |_, _, _| Ok(false)).is_err());
    }

    /// Found by the `trace_pages` fuzz target: a header field holding a map of 71 million
    /// boolean pairs (whose elements the skipper took for zero-byte boolean fields) kept
    /// the reader looping for seconds; booleans in collections take a byte, and a
    /// collection longer than the bytes left is refused at once.
    #[test]
    fn collections_longer_than_the_chunk_are_refused_at_once() {
        // {1: i32 0, 2: i32 -337, 3: i32 -17, 5: bool, 12: map<bool, bool> (4 194 294 pairs)}
        let b = [
            0x15, 0x00, 0x15, 0xa0, 0x05, 0x15, 0x21, 0x21, 0x7b, 0xf6, 0xff, 0xff, 0x01, 0x21,
        ];
        let mut p = Thrift { b: &b, pos: 0 };
        let e = p.strukt(0, |_, _, _| Ok(false)).unwrap_err();
        assert!(e.to_string().contains("runs past the column chunk"), "{e}");
        let slow =
            include_bytes!("../../tests/fuzz/corpus/trace_pages/slow-thrift-map-of-booleans.bin");
        let t = std::time::Instant::now();
        assert!(
            ZstdPages::new(slow.to_vec(), 1 << 20)
                .next()
                .unwrap()
                .is_err()
        );
        assert!(t.elapsed().as_secs_f64() < 1.0);
    }
}
