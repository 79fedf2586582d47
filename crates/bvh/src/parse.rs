//! The BVH reader: a token stream with line numbers for the hierarchy, then one frame per line
//! for the motion. Iterative (an explicit stack, no recursion), so a hostile nesting depth
//! cannot overflow the stack; every defect becomes a [`ParseError`].

use std::collections::HashSet;
use std::str::{Lines, SplitAsciiWhitespace};

use nalgebra::Vector3;

use crate::bvh::{Bvh, Channel, Joint};
use crate::error::{ParseError, ParseErrorKind};

/// Whitespace-separated tokens, each with its 1-based line number.
struct Lexer<'a> {
    lines: std::iter::Enumerate<Lines<'a>>,
    line: usize,
    tokens: SplitAsciiWhitespace<'a>,
    peeked: Option<&'a str>,
}

impl<'a> Lexer<'a> {
    fn new(text: &'a str) -> Self {
        Lexer {
            lines: text.lines().enumerate(),
            line: 0,
            tokens: "".split_ascii_whitespace(),
            peeked: None,
        }
    }

    fn next(&mut self) -> Option<&'a str> {
        if let Some(token) = self.peeked.take() {
            return Some(token);
        }
        loop {
            if let Some(token) = self.tokens.next() {
                return Some(token);
            }
            let (index, line) = self.lines.next()?;
            self.line = index + 1;
            self.tokens = line.split_ascii_whitespace();
        }
    }

    fn peek(&mut self) -> Option<&'a str> {
        if self.peeked.is_none() {
            self.peeked = self.next();
        }
        self.peeked
    }

    fn error(&self, kind: ParseErrorKind) -> ParseError {
        ParseError {
            line: self.line.max(1),
            kind,
        }
    }

    /// The next token, or an "ends early" error naming what was expected.
    fn require(&mut self, expected: &'static str) -> Result<&'a str, ParseError> {
        self.next()
            .ok_or_else(|| self.error(ParseErrorKind::UnexpectedEnd { expected }))
    }

    /// The next token, which must be `keyword` (compared ignoring ASCII case).
    fn keyword(&mut self, keyword: &'static str) -> Result<(), ParseError> {
        let token = self.require(keyword)?;
        if token.eq_ignore_ascii_case(keyword) {
            Ok(())
        } else {
            Err(self.unexpected(keyword, token))
        }
    }

    fn unexpected(&self, expected: &'static str, found: &str) -> ParseError {
        self.error(ParseErrorKind::Unexpected {
            expected,
            found: found.to_owned(),
        })
    }

    fn number(&mut self, what: &'static str) -> Result<f64, ParseError> {
        let token = self.require(what)?;
        parse_finite(token, what).map_err(|kind| self.error(kind))
    }

    fn count(&mut self, what: &'static str) -> Result<usize, ParseError> {
        let token = self.require(what)?;
        token.parse().map_err(|_| {
            self.error(ParseErrorKind::InvalidNumber {
                what,
                token: token.to_owned(),
            })
        })
    }

    /// The text after the current line, one line at a time, for the motion section. Any
    /// token still pending on the current line is an error.
    fn into_remaining_lines(
        mut self,
    ) -> Result<(usize, std::iter::Enumerate<Lines<'a>>), ParseError> {
        match self.peeked.take().or_else(|| self.tokens.next()) {
            Some(token) => Err(self.unexpected("end of line", token)),
            None => Ok((self.line, self.lines)),
        }
    }
}

fn parse_finite(token: &str, what: &'static str) -> Result<f64, ParseErrorKind> {
    let value: f64 = token.parse().map_err(|_| ParseErrorKind::InvalidNumber {
        what,
        token: token.to_owned(),
    })?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParseErrorKind::NonFinite {
            what,
            token: token.to_owned(),
        })
    }
}

pub(crate) fn parse(text: &str) -> Result<Bvh, ParseError> {
    let mut lexer = Lexer::new(text);
    lexer.keyword("HIERARCHY")?;
    let (joints, channel_count) = parse_hierarchy(&mut lexer)?;
    let (frame_count, frame_time_s) = parse_motion_header(&mut lexer)?;
    let values = parse_frames(lexer, frame_count, channel_count)?;
    Ok(Bvh {
        joints,
        frame_time_s,
        channel_count,
        values,
    })
}

/// `ROOT name { … }` with nested `JOINT`s and `End Site`s; returns the joints in file order
/// and the total channel count.
fn parse_hierarchy(lexer: &mut Lexer<'_>) -> Result<(Vec<Joint>, usize), ParseError> {
    lexer.keyword("ROOT")?;
    let mut joints: Vec<Joint> = Vec::new();
    let mut names = HashSet::new();
    let mut channel_count = 0;
    // Indices of the joints whose braces are open, innermost last.
    let mut open: Vec<usize> = Vec::new();
    let mut parent = None;
    loop {
        // At a joint header: its name has yet to be read.
        let name = lexer.require("a joint name")?;
        if name == "{" || name == "}" {
            return Err(lexer.unexpected("a joint name", name));
        }
        if !names.insert(name) {
            return Err(lexer.error(ParseErrorKind::DuplicateJointName {
                name: name.to_owned(),
            }));
        }
        lexer.keyword("{")?;
        lexer.keyword("OFFSET")?;
        let offset = parse_vector(lexer)?;
        let channels = parse_channels(lexer, name)?;
        joints.push(Joint {
            name: name.to_owned(),
            parent,
            offset,
            first_channel: channel_count,
            channels,
            end_site: None,
        });
        channel_count += joints.last().map_or(0, |joint| joint.channels.len());
        open.push(joints.len() - 1);

        // The joint's body: children, End Sites and closing braces, until the next header.
        loop {
            let Some(&current) = open.last() else {
                // The root's brace closed: the hierarchy is complete.
                return match lexer.peek() {
                    Some(token) if token.eq_ignore_ascii_case("ROOT") => {
                        lexer.next();
                        let name = lexer.require("a joint name")?;
                        Err(lexer.error(ParseErrorKind::MultipleRoots {
                            name: name.to_owned(),
                        }))
                    }
                    _ => Ok((joints, channel_count)),
                };
            };
            let token = lexer.require("JOINT, End Site or `}`")?;
            if token.eq_ignore_ascii_case("JOINT") {
                parent = Some(current);
                break;
            } else if token.eq_ignore_ascii_case("End") {
                lexer.keyword("Site")?;
                lexer.keyword("{")?;
                lexer.keyword("OFFSET")?;
                let end_site = parse_vector(lexer)?;
                lexer.keyword("}")?;
                joints[current].end_site = Some(end_site);
            } else if token == "}" {
                open.pop();
            } else if token.eq_ignore_ascii_case("ROOT") {
                let name = lexer.require("a joint name")?;
                return Err(lexer.error(ParseErrorKind::MultipleRoots {
                    name: name.to_owned(),
                }));
            } else {
                return Err(lexer.unexpected("JOINT, End Site or `}`", token));
            }
        }
    }
}

fn parse_vector(lexer: &mut Lexer<'_>) -> Result<Vector3<f64>, ParseError> {
    Ok(Vector3::new(
        lexer.number("OFFSET x")?,
        lexer.number("OFFSET y")?,
        lexer.number("OFFSET z")?,
    ))
}

/// `CHANNELS n name…`. The line is optional in the wild for channel-less joints, so its
/// absence means no channels.
fn parse_channels(lexer: &mut Lexer<'_>, joint: &str) -> Result<Vec<Channel>, ParseError> {
    if !lexer
        .peek()
        .is_some_and(|token| token.eq_ignore_ascii_case("CHANNELS"))
    {
        return Ok(Vec::new());
    }
    lexer.next();
    let declared = lexer.count("the channel count")?;
    if declared > Channel::ALL.len() {
        return Err(lexer.error(ParseErrorKind::TooManyChannels { declared }));
    }
    let mut channels = Vec::with_capacity(declared);
    for _ in 0..declared {
        let token = lexer.require("a channel name")?;
        let channel = Channel::from_name(token).ok_or_else(|| {
            lexer.error(ParseErrorKind::UnknownChannel {
                token: token.to_owned(),
            })
        })?;
        if channels.contains(&channel) {
            return Err(lexer.error(ParseErrorKind::DuplicateChannel {
                joint: joint.to_owned(),
                channel: channel.name(),
            }));
        }
        channels.push(channel);
    }
    if lexer.peek().and_then(Channel::from_name).is_some() {
        lexer.next();
        return Err(lexer.error(ParseErrorKind::ChannelCountMismatch { declared }));
    }
    Ok(channels)
}

/// `MOTION`, `Frames: n`, `Frame Time: t` (the colon may stick to the keyword or stand alone).
fn parse_motion_header(lexer: &mut Lexer<'_>) -> Result<(usize, f64), ParseError> {
    lexer.keyword("MOTION")?;
    let frames = lexer.require("Frames:")?;
    let frame_count = match frames.split_once(':') {
        Some((keyword, "")) if keyword.eq_ignore_ascii_case("Frames") => {
            lexer.count("the frame count")?
        }
        Some((keyword, count)) if keyword.eq_ignore_ascii_case("Frames") => {
            count.parse().map_err(|_| {
                lexer.error(ParseErrorKind::InvalidNumber {
                    what: "the frame count",
                    token: count.to_owned(),
                })
            })?
        }
        _ if frames.eq_ignore_ascii_case("Frames") => {
            lexer.keyword(":")?;
            lexer.count("the frame count")?
        }
        _ => return Err(lexer.unexpected("Frames:", frames)),
    };
    lexer.keyword("Frame")?;
    let time = lexer.require("Time:")?;
    if time.eq_ignore_ascii_case("Time") {
        lexer.keyword(":")?;
    } else if !time.eq_ignore_ascii_case("Time:") {
        return Err(lexer.unexpected("Time:", time));
    }
    let frame_time_s = lexer.number("the frame time")?;
    if frame_time_s <= 0.0 {
        return Err(lexer.error(ParseErrorKind::NonPositiveFrameTime {
            value: frame_time_s,
        }));
    }
    Ok((frame_count, frame_time_s))
}

/// One frame per non-blank line, exactly `channel_count` finite values each.
fn parse_frames(
    lexer: Lexer<'_>,
    frame_count: usize,
    channel_count: usize,
) -> Result<Vec<f64>, ParseError> {
    let (mut last_line, lines) = lexer.into_remaining_lines()?;
    // The declared count is untrusted: reserve no more than the text could hold.
    let mut values = Vec::with_capacity(frame_count.saturating_mul(channel_count).min(1 << 24));
    let mut frame = 0;
    for (index, line) in lines {
        last_line = index + 1;
        let error = |kind| ParseError {
            line: last_line,
            kind,
        };
        if line.trim().is_empty() {
            continue;
        }
        if frame == frame_count {
            return Err(error(ParseErrorKind::FrameCountMismatch {
                declared: frame_count,
                found: frame + 1,
            }));
        }
        let start = values.len();
        for token in line.split_ascii_whitespace() {
            values.push(parse_finite(token, "a channel value").map_err(error)?);
        }
        let found = values.len() - start;
        if found != channel_count {
            return Err(error(ParseErrorKind::FrameValueCount {
                frame,
                expected: channel_count,
                found,
            }));
        }
        frame += 1;
    }
    if frame != frame_count {
        return Err(ParseError {
            line: last_line.max(1),
            kind: ParseErrorKind::FrameCountMismatch {
                declared: frame_count,
                found: frame,
            },
        });
    }
    Ok(values)
}
