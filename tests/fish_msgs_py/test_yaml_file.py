"""Reading a YAML file: the caller's error type, naming the file and what is wrong."""

import pytest

from fish_msgs_py.yaml_file import read_yaml, read_yaml_mapping


class CallersError(ValueError):
    """Stands for a package's own error type."""


def test_a_missing_or_malformed_file_is_refused_in_the_caller_s_type_with_its_name(tmp_path):
    missing = tmp_path / 'nothing.yaml'
    with pytest.raises(CallersError, match=rf'^markers file {missing}: cannot read it \(No such'):
        read_yaml(missing, CallersError, 'markers file')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(CallersError) as info:
        read_yaml(bad, CallersError)
    assert str(info.value) == (
        f"{bad} is not valid YAML at line 2, column 1: expected ',' or ']', but got '<stream end>'"
    )


def test_a_document_that_is_not_a_mapping_says_what_it_holds(tmp_path):
    path = tmp_path / 'list.yaml'
    path.write_text('- 1\n- 2\n')
    assert read_yaml(path) == [1, 2]
    with pytest.raises(CallersError) as info:
        read_yaml_mapping(path, CallersError, 'system description', 'a mapping with nodes')
    assert str(info.value) == (
        f'system description {path}: expected a mapping with nodes; the file holds a list'
    )
    path.write_text('# only a comment\n')
    with pytest.raises(CallersError, match='the file holds nothing$'):
        read_yaml_mapping(path, CallersError)
    path.write_text('nodes: {cpg: {}}\n')
    assert read_yaml_mapping(path, CallersError) == {'nodes': {'cpg': {}}}
