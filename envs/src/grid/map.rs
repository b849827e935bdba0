//! Grid-world maps from text (`docs/algorithms.md#grid-worlds`): `#` obstacle, `.` free, `S` start, `G` goal, one
//! line per row, every row of the same length, exactly one `S` and one `G`.
//!
//! Cells are numbered row-major from the top-left: the cell on line `r + 1`, column `c + 1` of
//! the text has index `r · cols + c`. That index is the grid world's observation.
//!
//! A line ending in `\r` (a Windows file) is read without it, and blank lines at the end of the
//! text are ignored. Anything else that breaks a rule — an unknown character (a space or a tab
//! too), a row of another length (a blank line inside the map too), no start or two, no goal or
//! two, a goal that cannot be reached from the start — is refused with a [`MapError`] naming the
//! line and the column (1-based).

use std::collections::VecDeque;
use std::fmt;

/// The four moves, in the order of the action indices: 0 up, 1 down, 2 left, 3 right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Action 0: one row up (towards line 1).
    Up,
    /// Action 1: one row down.
    Down,
    /// Action 2: one column left.
    Left,
    /// Action 3: one column right.
    Right,
}

impl Direction {
    /// All four, in action order.
    pub const ALL: [Direction; 4] = [
        Direction::Up,
        Direction::Down,
        Direction::Left,
        Direction::Right,
    ];

    /// The direction of action `a` (`None` for `a ≥ 4`).
    pub fn from_action(a: usize) -> Option<Direction> {
        Direction::ALL.get(a).copied()
    }

    /// The action index.
    pub fn action(self) -> usize {
        self as usize
    }
}

/// Why a map text was refused. Lines and columns are 1-based and count characters.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MapError {
    /// No row at all.
    #[error(
        "line 1, column 1: the map is empty; write one line per row using `#` (obstacle), `.` (free), `S` (start) and `G` (goal)"
    )]
    Empty,
    /// A character that is not `#`, `.`, `S` or `G`.
    #[error(
        "line {line}, column {column}: unknown character {found:?}; a map uses only `#` (obstacle), `.` (free), `S` (start) and `G` (goal)"
    )]
    UnknownChar {
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// The character.
        found: char,
    },
    /// A row of another length than the first.
    #[error(
        "line {line}, column {column}: the row has {found} cells but line {first_line} has {expected}; every row must have the same length"
    )]
    Ragged {
        /// Line.
        line: usize,
        /// The first column past the shorter of the two rows.
        column: usize,
        /// The width of the first row.
        expected: usize,
        /// The width of this row.
        found: usize,
        /// The line of the first row.
        first_line: usize,
    },
    /// A second `S`.
    #[error(
        "line {line}, column {column}: a second start `S` (the first is at line {first_line}, column {first_column}); a map has exactly one"
    )]
    DuplicateStart {
        /// Line of the second start.
        line: usize,
        /// Column of the second start.
        column: usize,
        /// Line of the first start.
        first_line: usize,
        /// Column of the first start.
        first_column: usize,
    },
    /// A second `G`.
    #[error(
        "line {line}, column {column}: a second goal `G` (the first is at line {first_line}, column {first_column}); a map has exactly one"
    )]
    DuplicateGoal {
        /// Line of the second goal.
        line: usize,
        /// Column of the second goal.
        column: usize,
        /// Line of the first goal.
        first_line: usize,
        /// Column of the first goal.
        first_column: usize,
    },
    /// No `S`: reported at the end of the map (its last line, one column past its last cell).
    #[error(
        "line {line}, column {column}: end of the map without a start `S`; mark exactly one free cell with `S`"
    )]
    MissingStart {
        /// The last line.
        line: usize,
        /// One past the last column.
        column: usize,
    },
    /// No `G`: reported at the end of the map.
    #[error(
        "line {line}, column {column}: end of the map without a goal `G`; mark exactly one free cell with `G`"
    )]
    MissingGoal {
        /// The last line.
        line: usize,
        /// One past the last column.
        column: usize,
    },
    /// Obstacles separate the goal from the start.
    #[error(
        "line {line}, column {column}: the goal cannot be reached from the start at line {start_line}, column {start_column}; open a path through the obstacles"
    )]
    Unreachable {
        /// Line of the goal.
        line: usize,
        /// Column of the goal.
        column: usize,
        /// Line of the start.
        start_line: usize,
        /// Column of the start.
        start_column: usize,
    },
}

/// A parsed map.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridMap {
    rows: usize,
    cols: usize,
    blocked: Vec<bool>,
    start: usize,
    goal: usize,
}

impl GridMap {
    /// Parses a map text (module docs).
    pub fn parse(text: &str) -> Result<GridMap, MapError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines: Vec<&str> = text
            .split('\n')
            .map(|l| l.strip_suffix('\r').unwrap_or(l))
            .collect();
        while lines.last().is_some_and(|l| l.is_empty()) {
            lines.pop();
        }
        if lines.is_empty() {
            return Err(MapError::Empty);
        }
        let first_line = lines.iter().position(|l| !l.is_empty()).unwrap_or(0) + 1;
        let cols = lines[first_line - 1].chars().count();
        let mut blocked = Vec::with_capacity(lines.len() * cols);
        let mut start: Option<(usize, usize)> = None;
        let mut goal: Option<(usize, usize)> = None;
        for (r, line) in lines.iter().enumerate() {
            let mut width = 0;
            for (c, ch) in line.chars().enumerate() {
                let here = (r + 1, c + 1);
                match ch {
                    '#' => blocked.push(true),
                    '.' => blocked.push(false),
                    'S' => {
                        if let Some((fl, fc)) = start {
                            return Err(MapError::DuplicateStart {
                                line: here.0,
                                column: here.1,
                                first_line: fl,
                                first_column: fc,
                            });
                        }
                        start = Some(here);
                        blocked.push(false);
                    }
                    'G' => {
                        if let Some((fl, fc)) = goal {
                            return Err(MapError::DuplicateGoal {
                                line: here.0,
                                column: here.1,
                                first_line: fl,
                                first_column: fc,
                            });
                        }
                        goal = Some(here);
                        blocked.push(false);
                    }
                    other => {
                        return Err(MapError::UnknownChar {
                            line: here.0,
                            column: here.1,
                            found: other,
                        });
                    }
                }
                width += 1;
                if width > cols {
                    return Err(MapError::Ragged {
                        line: r + 1,
                        column: cols + 1,
                        expected: cols,
                        found: line.chars().count(),
                        first_line,
                    });
                }
            }
            if width != cols {
                return Err(MapError::Ragged {
                    line: r + 1,
                    column: width + 1,
                    expected: cols,
                    found: width,
                    first_line,
                });
            }
        }
        let rows = lines.len();
        let end = (rows, lines[rows - 1].chars().count() + 1);
        let start = start.ok_or(MapError::MissingStart {
            line: end.0,
            column: end.1,
        })?;
        let goal = goal.ok_or(MapError::MissingGoal {
            line: end.0,
            column: end.1,
        })?;
        let index = |(line, column): (usize, usize)| (line - 1) * cols + (column - 1);
        let map = GridMap {
            rows,
            cols,
            blocked,
            start: index(start),
            goal: index(goal),
        };
        if map.distances_to(map.goal)[map.start].is_none() {
            return Err(MapError::Unreachable {
                line: goal.0,
                column: goal.1,
                start_line: start.0,
                start_column: start.1,
            });
        }
        Ok(map)
    }

    /// Number of rows (lines).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of cells, rows · cols: the size of the observation space.
    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// The start cell's index.
    pub fn start(&self) -> usize {
        self.start
    }

    /// The goal cell's index.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The index of (row, column), both 0-based from the top-left.
    pub fn index(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }

    /// The 0-based (row, column) of a cell index.
    pub fn position(&self, cell: usize) -> (usize, usize) {
        (cell / self.cols, cell % self.cols)
    }

    /// Whether a cell is an obstacle (cells outside the map count as obstacles).
    pub fn is_blocked(&self, cell: usize) -> bool {
        self.blocked.get(cell).copied().unwrap_or(true)
    }

    /// The cell reached by moving from `cell` in `dir`: `cell` itself when the move would leave
    /// the map or enter an obstacle (or when `cell` is not a cell of the map).
    pub fn neighbour(&self, cell: usize, dir: Direction) -> usize {
        let (r, c) = self.position(cell);
        let target = match dir {
            Direction::Up if r > 0 => Some(cell - self.cols),
            Direction::Down if r + 1 < self.rows => Some(cell + self.cols),
            Direction::Left if c > 0 => Some(cell - 1),
            Direction::Right if c + 1 < self.cols => Some(cell + 1),
            _ => None,
        };
        match target {
            Some(t) if !self.is_blocked(t) => t,
            _ => cell,
        }
    }

    /// Breadth-first distances (in moves through free cells) from every cell to `target`; `None`
    /// for obstacles and cells that cannot reach it. Moves are symmetric, so this is also the
    /// distance from `target`.
    pub fn distances_to(&self, target: usize) -> Vec<Option<usize>> {
        let mut dist = vec![None; self.cells()];
        if self.is_blocked(target) {
            return dist;
        }
        dist[target] = Some(0);
        let mut queue = VecDeque::from([target]);
        while let Some(cell) = queue.pop_front() {
            let d = dist[cell].unwrap_or(0);
            for dir in Direction::ALL {
                let next = self.neighbour(cell, dir);
                if dist[next].is_none() {
                    dist[next] = Some(d + 1);
                    queue.push_back(next);
                }
            }
        }
        dist
    }

    /// The length of a shortest path from the start to the goal (with deterministic moves).
    pub fn shortest_path_length(&self) -> usize {
        // `parse` refused maps whose goal cannot be reached.
        self.distances_to(self.goal)[self.start].unwrap_or(usize::MAX)
    }

    /// The map as text again (`parse(map.to_string()) == map`).
    pub fn to_text(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for GridMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in 0..self.rows {
            for c in 0..self.cols {
                let cell = self.index(r, c);
                let ch = if cell == self.start {
                    'S'
                } else if cell == self.goal {
                    'G'
                } else if self.blocked[cell] {
                    '#'
                } else {
                    '.'
                };
                write!(f, "{ch}")?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_round_trips() {
        let text = "#.G\nS..\n";
        let map = GridMap::parse(text).unwrap();
        assert_eq!((map.rows(), map.cols()), (2, 3));
        assert_eq!(map.start(), 3);
        assert_eq!(map.goal(), 2);
        assert!(map.is_blocked(0));
        assert_eq!(map.to_text(), text);
        assert_eq!(GridMap::parse(&map.to_text()).unwrap(), map);
        assert_eq!(map.shortest_path_length(), 3);
    }

    #[test]
    fn windows_line_endings_and_trailing_blank_lines_are_accepted() {
        let map = GridMap::parse("S.\r\n.G\r\n\r\n\n").unwrap();
        assert_eq!((map.rows(), map.cols()), (2, 2));
    }

    #[test]
    fn moves_stop_at_borders_and_obstacles() {
        let map = GridMap::parse("S#\n.G").unwrap();
        assert_eq!(map.neighbour(0, Direction::Up), 0);
        assert_eq!(map.neighbour(0, Direction::Left), 0);
        assert_eq!(map.neighbour(0, Direction::Right), 0);
        assert_eq!(map.neighbour(0, Direction::Down), 2);
        assert_eq!(map.neighbour(2, Direction::Right), 3);
    }
}
